r"""The frozen configuration of a closed loop, shared by every backend.

:class:`~biofish_pin.sim.simulator.Simulator` checks its arguments once and freezes them into a
:class:`LoopConfig`; a backend (:mod:`biofish_pin.sim.backends.python`, the readable reference, and
:mod:`biofish_pin.sim.backends.compiled`, the compiled core) is a module with two functions behind one
seam:

* ``unsupported(config) -> str | None``: why it cannot run this configuration (None: it can);
* ``run(config, q0, v0, duration, t0, progress) -> SimulationResult``.

The loop, whatever runs it: at control step :math:`p` (period ``dt_control``) the guidance
(a :class:`~biofish_pin.references.trajectories.StatefulReference`) is updated every ``guidance_every``
control steps, the controller sees :math:`(q_p, v_p)` and the reference and returns
:math:`\tau_p`, which the actuator shapes and holds over ``substeps`` plant steps.  The
Lemma-1 margin is an observer of the loop: it is logged every ``lemma1_every``-th logged
step (0: never) for a controller that reports the inertia it used (``last_inertia``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .._validation import check_positive
from ..actuator import Actuator
from ..control.base import Controller
from ..exceptions import InvalidParameterError
from ..plant import Plant
from ..references.trajectories import Reference, StatefulReference
from ..resources import MAX_CONTROL_STEPS, human_bytes

#: Control steps of reference a run precomputes at once (a longer run streams it in
#: blocks of this many steps, so its memory stays that of its log).
REFERENCE_BLOCK_STEPS = 1 << 16


def run_bytes(nq: int, nv: int, periods: float, log_every: int, members: int = 1) -> float:
    """Memory of a run of ``periods`` control periods and ``members`` loops [bytes]: their
    logs (state, accelerations, torques, reference and errors at every kept row: 8 bytes
    times ``2 nq + 8 nv + 2`` per row) and one block of the streamed reference they share
    (:data:`REFERENCE_BLOCK_STEPS` steps of ``3 nv`` values); ``inf`` when not representable."""
    if not math.isfinite(periods):
        return math.inf
    steps = math.floor(periods + 1e-9) + 1.0
    rows = (steps - 1.0) // log_every + 1.0
    block = min(steps, REFERENCE_BLOCK_STEPS)
    return members * 8.0 * rows * (2 * nq + 8 * nv + 2) + 8.0 * block * 3 * nv


@dataclass(frozen=True)
class LoopConfig:
    """Everything that defines a closed loop (checked by the simulator).

    Attributes:
        plant: the true plant.
        controller: the feedback law.
        reference: the reference trajectory (a :class:`StatefulReference` is guidance).
        actuator: what stands between command and plant.
        dt_control: control period [s].
        substeps: plant steps per control period.
        integrator: ``"semi_implicit"`` or ``"rk4"``.
        divergence_bound: stop when ‖q‖ or ‖v‖ exceeds it.
        log_every: keep every ``log_every``-th control step.
        lemma1_every: Lemma-1 margin every ``lemma1_every``-th control step (0: off).
        guidance_every: control steps between two guidance updates (1: every step).
    """

    plant: Plant
    controller: Controller
    reference: Reference
    actuator: Actuator
    dt_control: float
    substeps: int
    integrator: str
    divergence_bound: float
    log_every: int = 1
    lemma1_every: int = 0
    guidance_every: int = 1

    @property
    def dt_plant(self) -> float:
        """The plant step ``dt_control / substeps`` [s]."""
        return self.dt_control / self.substeps

    @property
    def guided(self) -> bool:
        """True when the reference is state-dependent guidance."""
        return isinstance(self.reference, StatefulReference)

    @property
    def guidance_period(self) -> float:
        """Time between two guidance updates [s]."""
        return self.guidance_every * self.dt_control

    def steps(self, duration: float) -> int:
        """Control steps of a ``duration`` [s] run (the first sample at t0 included)."""
        return int(math.floor(duration / self.dt_control + 1e-9)) + 1

    def rows(self, n: int) -> int:
        """Logged rows of a run of ``n`` control steps."""
        return (n - 1) // self.log_every + 1

    def log_bytes(self, duration: float, members: int = 1) -> float:
        """Memory a ``duration`` [s] run of ``members`` loops allocates [bytes]
        (:func:`run_bytes`)."""
        return run_bytes(
            self.plant.nq, self.plant.nv, duration / self.dt_control, self.log_every, members
        )

    def check_run(
        self, duration: float, max_bytes: float, members: int = 1, advice: str = ""
    ) -> float:
        """Check a ``duration`` [s] run of ``members`` loops before it starts; returns the
        memory it will allocate [bytes].

        Raises:
            InvalidParameterError: a duration that is not finite and positive, shorter than one
                control period or longer than :data:`~biofish_pin.resources.MAX_CONTROL_STEPS`
                steps, or logs larger than ``max_bytes`` (the message names the size and the
                ``log_every`` that would fit; ``advice`` says what else would).
        """
        duration = check_positive("duration", duration)
        if duration < self.dt_control * (1.0 - 1e-9):
            raise InvalidParameterError(
                "duration", duration, f"at least one control period ({self.dt_control:g} s)"
            )
        if duration / self.dt_control > MAX_CONTROL_STEPS:
            raise InvalidParameterError(
                "duration",
                duration,
                f"at most {MAX_CONTROL_STEPS:.0e} control steps "
                f"({MAX_CONTROL_STEPS * self.dt_control:.3g} s at dt_control={self.dt_control:g} s)",
            )
        size = self.log_bytes(duration, members)
        if size > max_bytes:
            need = int(math.ceil(size * self.log_every / max_bytes))
            what = "a run" if members == 1 else f"a batch of {members} runs"
            raise InvalidParameterError(
                "duration",
                duration,
                f"{what} whose log fits in {human_bytes(max_bytes)}; this one needs "
                f"{human_bytes(size)} at log_every={self.log_every} "
                f"(use log_every / --log-every {need} or more{advice})",
            )
        return size

    def info(self, backend: str) -> dict:
        """The run settings a result carries in ``info``."""
        return {
            "integrator": self.integrator,
            "dt_control": self.dt_control,
            "dt_plant": self.dt_plant,
            "plant_substeps": self.substeps,
            "log_every": self.log_every,
            "guidance_period": self.guidance_period if self.guided else None,
            "actuator": self.actuator.describe(),
            "controller": type(self.controller).__name__,
            "backend": backend,
        }
