r"""Closed-loop simulation: fixed-step plant integration under a sampled controller.

:class:`Simulator` checks a loop's parts once, freezes them into a
:class:`~biofish_pin.sim.config.LoopConfig` and hands each run to a backend behind one seam:

* :mod:`biofish_pin.sim.backends.compiled`: the compiled core.  With a controller that has a compiled
  form the whole loop runs in C++; with any other (a researcher's own law in Python) the
  plant, actuator, sub-steps, logging and divergence guard stay in C++ and the law is called
  once per control period (MuJoCo's ``mj_step`` loop); guidance is called every
  ``guidance_period`` and the loop between two calls runs compiled.
* :mod:`biofish_pin.sim.backends.python`: the readable reference (``backend="python"``), which the
  compiled core is tested against.

A run returns a :class:`~biofish_pin.result.SimulationResult` (every array with time first).
A run whose state becomes non-finite or exceeds ``divergence_bound`` raises
:class:`~biofish_pin.exceptions.SimulationDiverged` with the partial result attached.  The
torque that reaches the plant is owned by an :class:`~biofish_pin.actuator.Actuator`; the
controller is told the torque actually applied (mean over the control period).  Long runs
can log every ``log_every``-th control step; the log's size is estimated before the run and
a run whose log would not fit is refused.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .._validation import as_vector, check_finite, check_positive
from ..actuator import Actuator
from ..control.base import Controller
from ..exceptions import InvalidParameterError, SimulationDiverged
from ..integrators import get_integrator
from ..plant import Plant
from ..references.trajectories import Reference, StatefulReference
from ..resources import MAX_LOG_BYTES
from ..result import SimulationResult
from .backends import compiled
from .backends import python as loop_python
from .config import LoopConfig

#: Default time between two guidance updates [s] (real AUV guidance runs at 10–50 Hz).
GUIDANCE_PERIOD = 0.02

__all__ = ["GUIDANCE_PERIOD", "Simulator"]  # SimulationResult: biofish_pin.result


def check_actuation(controller: Controller, actuator: Actuator) -> None:
    """Refuse a law that commands every coordinate on actuators that span fewer directions.

    Raises:
        InvalidParameterError: naming the law, the actuators' rank and the direction (a unit
            generalized force, model coordinates) they cannot produce.
    """
    allocator = getattr(actuator, "allocator", None)
    if allocator is None or not getattr(controller, "commands_every_coordinate", False):
        return
    nv = actuator.nv
    if allocator.rank < nv:
        missing = np.linalg.eigh(np.eye(nv) - allocator.span)[1][:, -1]
        raise InvalidParameterError(
            "controller",
            type(controller).__name__,
            f"a law for the directions the actuators span: they span {allocator.rank} of {nv} "
            f"(not {np.round(missing, 3).tolist()}), and this law commands every coordinate",
        )


class Simulator:
    """Closed-loop simulator of a plant and a controller.

    Args:
        plant: the true plant (:class:`~biofish_pin.plant.Plant`).
        controller: any :class:`~biofish_pin.control.base.Controller`.
        reference: the reference trajectory.
        dt_control: control period [s].
        dt_plant: plant step [s]; must divide ``dt_control`` (default: equal).
        integrator: ``"semi_implicit"`` (default) or ``"rk4"``.
        actuator: the :class:`~biofish_pin.actuator.Actuator` between command and plant
            (default: ideal, every command passes unchanged).
        saturation: shortcut for ``Actuator(nv, limits=saturation)`` [N, N·m] (not with
            ``actuator``).
        divergence_bound: stop when the Euclidean norm of ``q`` or of ``v`` exceeds this.
        log_lemma1: log the Lemma-1 margin (default: for a law that reports its nominal
            inertia, ``Controller.reports_nominal_inertia``: the TDE family).
        lemma1_every: log it at every ``lemma1_every``-th control step (default 1: every
            step; other steps hold NaN). Each margin costs an 8×8 inverse and eigen-solve.
        log_every: keep every ``log_every``-th control step in the result (default 1).
        max_log_bytes: refuse runs whose log would exceed this size [bytes].
        guidance_period: time between two calls of a state-dependent reference
            (:class:`~biofish_pin.references.trajectories.StatefulReference`) [s]; a multiple of
            ``dt_control`` (default :data:`GUIDANCE_PERIOD`, 20 ms; ignored otherwise).
        backend: ``"auto"`` (default: the compiled core whenever the plant and the actuator
            have a compiled form, with the controller in Python when it has none; else
            Python), ``"compiled"`` (a typed error naming the part that has none) or
            ``"python"`` (the readable reference).

    Attributes:
        config: the frozen :class:`~biofish_pin.sim.config.LoopConfig` every backend runs.
    """

    def __init__(
        self,
        plant: Plant,
        controller: Controller,
        reference: Reference,
        *,
        dt_control: float,
        dt_plant: float | None = None,
        integrator: str = "semi_implicit",
        actuator: Actuator | None = None,
        saturation: ArrayLike | None = None,
        divergence_bound: float = 1e3,
        log_lemma1: bool | None = None,
        log_every: int = 1,
        max_log_bytes: float = MAX_LOG_BYTES,
        backend: str = "auto",
        lemma1_every: int = 1,
        guidance_period: float = GUIDANCE_PERIOD,
    ) -> None:
        if not isinstance(plant, Plant):
            raise InvalidParameterError("plant", type(plant).__name__, "a biofish_pin.Plant")
        if not isinstance(controller, Controller):
            raise InvalidParameterError(
                "controller", type(controller).__name__, "a biofish_pin.control.Controller"
            )
        if not isinstance(reference, Reference):
            raise InvalidParameterError(
                "reference", type(reference).__name__, "a biofish_pin.Reference"
            )
        dt_control = check_positive("dt_control", dt_control)
        dt_plant = dt_control if dt_plant is None else check_positive("dt_plant", dt_plant)
        ratio = dt_control / dt_plant
        if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
            raise InvalidParameterError(
                "dt_plant",
                dt_plant,
                f"a divisor of dt_control={dt_control} (ratio {ratio:.6g})",
            )
        substeps = int(round(ratio))
        get_integrator(integrator)  # checks the name
        nv = plant.nv
        if actuator is not None and saturation is not None:
            raise InvalidParameterError(
                "saturation", saturation, "None when an actuator is given (it owns the limits)"
            )
        if actuator is None:
            limits = None if saturation is None else np.abs(as_vector("saturation", saturation, nv))
            actuator = Actuator(nv, limits=limits)
        if not isinstance(actuator, Actuator) or actuator.nv != nv:
            raise InvalidParameterError("actuator", actuator, f"an Actuator with nv={nv}")
        divergence_bound = check_positive("divergence_bound", divergence_bound)
        check_actuation(controller, actuator)
        if controller.nv != nv or controller.nq != plant.nq:
            raise InvalidParameterError(
                "controller", f"nq={controller.nq}, nv={controller.nv}", f"nq={plant.nq}, nv={nv}"
            )
        ctrl_dt = getattr(controller, "dt", None)
        if ctrl_dt is not None and abs(ctrl_dt - dt_control) > 1e-9 * dt_control:
            raise InvalidParameterError(
                "controller.dt",
                ctrl_dt,
                f"the simulator's control period dt_control={dt_control:g} s "
                "(the controller's delay and difference quotients are built on it)",
            )
        for name, value in (("log_every", log_every), ("lemma1_every", lemma1_every)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise InvalidParameterError(name, value, "an integer >= 1")
        self.max_log_bytes = check_positive("max_log_bytes", max_log_bytes)
        law = getattr(controller, "law", controller)  # a law behind a sensing stage
        default = bool(getattr(law, "reports_nominal_inertia", False))
        log1 = default if log_lemma1 is None else bool(log_lemma1)
        guidance_every = 1
        if isinstance(reference, StatefulReference):
            gp = check_positive("guidance_period", guidance_period)
            guidance_every = int(round(gp / dt_control))
            if guidance_every < 1 or abs(guidance_every * dt_control - gp) > 1e-9 * gp:
                raise InvalidParameterError(
                    "guidance_period", gp, f"a whole multiple of dt_control={dt_control:g} s"
                )
        self.config = LoopConfig(
            plant=plant,
            controller=controller,
            reference=reference,
            actuator=actuator,
            dt_control=dt_control,
            substeps=substeps,
            integrator=integrator,
            divergence_bound=divergence_bound,
            log_every=int(log_every),
            lemma1_every=int(lemma1_every) if log1 else 0,
            guidance_every=guidance_every,
        )
        self.backend = compiled.check_backend(backend)
        if self.backend == "compiled":
            compiled.check_supported(self.config)

    # the configuration's parts, read-only: a changed loop is a new Simulator
    plant = property(lambda self: self.config.plant, doc="The true plant.")
    controller = property(lambda self: self.config.controller, doc="The feedback law.")
    reference = property(lambda self: self.config.reference, doc="The reference / guidance.")
    actuator = property(lambda self: self.config.actuator, doc="The actuator model.")
    dt_control = property(lambda self: self.config.dt_control, doc="Control period [s].")
    dt_plant = property(lambda self: self.config.dt_plant, doc="Plant step [s].")
    substeps = property(lambda self: self.config.substeps, doc="Plant steps per period.")
    integrator = property(lambda self: self.config.integrator, doc="Plant integrator.")
    divergence_bound = property(lambda self: self.config.divergence_bound, doc="‖q‖, ‖v‖ bound.")
    log_every = property(lambda self: self.config.log_every, doc="Logged every N steps.")
    log_lemma1 = property(lambda self: self.config.lemma1_every > 0, doc="Lemma 1 logged.")
    lemma1_every = property(lambda self: self.config.lemma1_every, doc="Lemma 1 every N steps.")

    def uses_compiled(self) -> bool:
        """True when :meth:`run` will run on the compiled core (whole or with the law in
        Python)."""
        if self.backend == "python":
            return False
        return compiled.unsupported(self.config) is None

    def why_not_compiled(self) -> str | None:
        """Why the compiled core cannot run this loop (None when it can)."""
        return compiled.unsupported(self.config)

    @property
    def saturation(self) -> np.ndarray | None:
        """The actuator's torque limits ``(nv,)`` [N, N·m], or None when unlimited."""
        return self.actuator.limits if self.actuator.saturates else None

    def log_bytes(self, duration: float) -> float:
        """Memory a ``duration`` [s] run allocates [bytes] (its log and one block of the
        streamed reference; :meth:`~biofish_pin.sim.config.LoopConfig.log_bytes`)."""
        return self.config.log_bytes(duration)

    def check_log(self, duration: float) -> float:
        """The log size of a ``duration`` [s] run [bytes]; refuses one that would not fit.

        Raises:
            InvalidParameterError: the log exceeds ``max_log_bytes``; the message names the
                size and the ``log_every`` (``--log-every``) that would fit.
        """
        return self.config.check_run(
            duration, self.max_log_bytes, advice=", or raise max_log_bytes"
        )

    def run(
        self,
        q0: ArrayLike,
        v0: ArrayLike,
        duration: float,
        *,
        t0: float = 0.0,
        progress: bool | None = None,
    ) -> SimulationResult:
        """Simulate ``duration`` [s] from ``(q0, v0)``; return a :class:`SimulationResult`.

        Args:
            t0: start time [s] (finite).
            progress: show a tqdm bar (None: only on a terminal and for runs over 10 000
                steps; Python backend).

        Raises:
            InvalidParameterError: a bad state, a run shorter than one control period,
                or a log larger than ``max_log_bytes`` (use ``log_every``).
            SimulationDiverged: with ``.result`` holding the samples computed so far.
        """
        model = self.plant.model
        q = as_vector("q0", q0, model.nq).copy()
        v = as_vector("v0", v0, model.nv).copy()
        t0 = check_finite("t0", t0)
        dt = self.config.dt_plant
        if np.spacing(abs(t0) + duration) > 1e-6 * dt:  # times t0 + k dt would round together
            raise InvalidParameterError(
                "t0", t0, f"a start time at which steps of {dt:g} s stay distinct in float64"
            )
        self.check_log(duration)
        backend = compiled if self.uses_compiled() else loop_python
        try:
            result = backend.run(self.config, q, v, duration, t0, progress)
        except SimulationDiverged as err:
            self._attach_measured(err.result)
            raise
        self._attach_measured(result)
        return result

    def _attach_measured(self, result: SimulationResult | None) -> None:
        """``q_measured`` / ``v_measured`` of a law behind a sensing stage (one that says what
        it read: :meth:`biofish_pin.sensing.stage.SensedController.measured`)."""
        measured = getattr(self.config.controller, "measured", None)
        if result is not None and result.q_measured is not None:
            return  # the compiled sensing stage logged it
        if result is not None and callable(measured):
            every = self.config.log_every
            result.q_measured, result.v_measured = measured(len(result.t), every)
