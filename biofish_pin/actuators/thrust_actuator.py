r"""Thrusters and joint motors in the loop: allocation, their dynamics, the force they make.

:class:`ThrustActuator` takes the place of :class:`~biofish_pin.actuator.Actuator` between a
controller and the plant. On each plant step of :math:`h` it allocates the commanded
generalized force :math:`\tau_c` (:class:`~biofish_pin.actuators.allocation.Allocator`),
turns each actuator's output into its command (:meth:`ThrustModel.command_for`), steps each
actuator's dynamics (rotor lag, thrust curve, limits) and applies
:math:`\tau = B f`, the generalized force the actuators actually produced. The simulator hands
that :math:`\tau` to the controller (``Controller.applied``), so a time-delay law's
:math:`\tau(t-\gamma)` is what the thrusters gave, never what was asked of them.

:math:`B` is constant: the actuators are joint motors and thrusters fixed to the floating base
of a free-flyer root (whose velocity is the base's own twist, so a base-fixed thruster's
column :math:`J^\top[d; 0]` never changes). Thrusters on a moving link or under the Euler
root are refused by name.

Fins and propellers (:mod:`~biofish_pin.actuators.flow`) make a force that depends on the
flow: before each plant step the simulator hands the actuator the state
(:meth:`ThrustActuator.observe`), which gives each of them the base's twist and its twist
relative to the water; their output ranges follow (a fin's lift grows with the square of the
speed), the allocation of a new command uses those ranges, and the generalized force is
:math:`B_{\text{fixed}} f + \sum_k [w_k; 0]`, each flow model's whole base wrench
:math:`w_k` (induced drag and shaft torque included).
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from .._validation import coordinate_indices
from ..actuator import Actuator
from ..exceptions import DimensionError, InvalidParameterError
from .allocation import Allocator, QPAllocator
from .flow import FlowModel
from .thrusters import ThrustModel

if TYPE_CHECKING:
    from ..plant import Plant

#: The allocations by name.
ALLOCATIONS: dict[str, type[Allocator]] = {"pinv": Allocator, "qp": QPAllocator}


class ThrustActuator(Actuator):
    """Allocation and actuator dynamics between command and plant (module docstring).

    Args:
        B: the actuator matrix ``(nv, m)`` (constant).
        models: one :class:`ThrustModel` per column of ``B``.
        names: one name per actuator (tables and errors).
        weights: the allocation weights (default 1).
        allocation: ``"pinv"`` (the redistributed pseudo-inverse, also compiled) or ``"qp"``
            (:class:`~biofish_pin.actuators.allocation.QPAllocator`, Python only).
        directions: the generalized coordinates the allocation serves (None: all): the
            outputs are allocated to produce the command on these rows of ``B`` alone (a law
            on a subset, ``TDEController(actuated=...)``), and whatever they produce on the
            others (a fin's side force) still reaches the plant.

    Attributes:
        outputs: each actuator's output over the last plant step [N, N·m].
        allocated: the outputs the allocator asked of them for the last command [N, N·m].
        commands: each actuator's last command.
    """

    def __init__(
        self,
        B: ArrayLike,
        models: Sequence[ThrustModel],
        names: Sequence[str] | None = None,
        weights: ArrayLike | None = None,
        allocation: str = "pinv",
        directions: ArrayLike | None = None,
    ) -> None:
        B = np.asarray(B, dtype=float)
        if B.ndim != 2:
            raise InvalidParameterError("B", B.shape, "an (nv, m) matrix")
        nv, m = B.shape
        B_alloc = B
        self.directions: np.ndarray | None = None
        if directions is not None:
            self.directions = coordinate_indices("directions", directions, nv)
            B_alloc = np.zeros_like(B)  # the other rows do not count in the allocation
            B_alloc[self.directions] = B[self.directions]
        models = list(models)
        if len(models) != m:
            raise DimensionError("models", (len(models),), (m,))
        for i, model in enumerate(models):
            if not isinstance(model, ThrustModel):
                raise InvalidParameterError(f"models[{i}]", model, "a ThrustModel")
        self.models = models
        self.names = list(names) if names is not None else [f"actuator_{i}" for i in range(m)]
        if len(self.names) != m:
            raise DimensionError("names", (len(self.names),), (m,))
        if allocation not in ALLOCATIONS:
            raise InvalidParameterError("allocation", allocation, f"one of {tuple(ALLOCATIONS)}")
        self.allocator = ALLOCATIONS[allocation](
            B_alloc,
            [mo.min_output for mo in models],
            [mo.max_output for mo in models],
            weights,
        )
        self.allocation = allocation
        self.flow = [i for i, mo in enumerate(models) if isinstance(mo, FlowModel)]
        if self.flow and nv < 6:
            raise InvalidParameterError("B", B.shape, "6 base rows first for fins and propellers")
        self.fixed = np.array([not isinstance(mo, FlowModel) for mo in models])
        super().__init__(nv)
        self.B = B.copy()
        self.dynamic = True  # every plant step moves the actuators' states
        self.saturates = True
        self.limits = np.full(nv, np.inf)  # no per-coordinate limit: the actuators' own apply
        self.reset()

    @property
    def ideal(self) -> bool:  # type: ignore[override]
        return False

    @property
    def reads_flow(self) -> bool:
        """True when some actuator's force depends on the flow (the simulator then calls
        :meth:`observe` before each plant step)."""
        return bool(self.flow)

    def observe(self, plant: Plant, q: np.ndarray, v: np.ndarray, t: float) -> None:
        """Hand the flow models the floating base's twist ``v[:6]`` [m/s, rad/s] and its twist
        relative to the plant's current at ``(q, t)``, and move their output ranges (a free-flyer
        root: ``v[:6]`` is the base's own twist in its frame)."""
        nu = np.asarray(v[:6], dtype=float)
        nu_r = nu
        current = None if plant.ctx is None else plant.ctx.current
        if current is not None and not current.is_still(t):
            R = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
            nu_r = nu.copy()
            nu_r[:3] -= R.T @ current.velocity(t)
        for i in self.flow:
            model = self.models[i]
            model.set_flow(nu, nu_r)  # type: ignore[attr-defined]
            self.allocator.lower[i], self.allocator.upper[i] = model.min_output, model.max_output

    def reset(self, tau0: ArrayLike | None = None) -> None:
        """Every actuator at rest (``tau0`` must be None or zero: rotors start still)."""
        if tau0 is not None and np.any(np.asarray(tau0, dtype=float) != 0.0):
            raise InvalidParameterError("tau0", tau0, "None: the actuators start at rest")
        for model in getattr(self, "models", ()):
            model.reset()
        m = len(getattr(self, "models", ()))
        self.outputs = np.zeros(m)
        self.commands = np.zeros(m)
        self.allocated = np.zeros(m)
        self.state = np.zeros(self.nv)
        self._last: bytes | None = None

    def step(self, tau_cmd: np.ndarray, h: float) -> np.ndarray:
        """The generalized force [N, N·m] the actuators produce over the next plant step."""
        key = np.asarray(tau_cmd, dtype=float).tobytes()
        if key != self._last:  # the same command over a control period's sub-steps
            f = self.allocated = self.allocator(tau_cmd)
            self.commands = np.array(
                [mo.command_for(x) for mo, x in zip(self.models, f, strict=True)]
            )
            self._last = key
        self.outputs = np.array(
            [mo.step(u, h) for mo, u in zip(self.models, self.commands, strict=True)]
        )
        self.state = self.force()
        return self.state

    def force(self) -> np.ndarray:
        """The generalized force [N, N·m] the actuators make in their present states (and,
        for fins and propellers, the flow last observed)."""
        if not self.flow:
            return self.B @ self.outputs
        tau = self.B[:, self.fixed] @ self.outputs[self.fixed]
        for i in self.flow:
            tau[:6] += self.models[i].wrench()  # type: ignore[attr-defined]
        return tau

    def usage(
        self,
        tau_cmd: ArrayLike,
        dt_control: float,
        substeps: int = 1,
        every: int = 1,
        *,
        plant: Plant | None = None,
        q: ArrayLike | None = None,
        v: ArrayLike | None = None,
    ) -> dict[str, Any]:
        """What the actuators did over a run, replayed from its commands (a fresh copy of this
        actuator; the actuators' state depends only on the commands): ``peak_output`` per
        actuator [N, N·m], ``saturated_s`` the time at least one actuator's allocated output
        sat at a limit [s], and ``saturated_share`` of the run.

        Args:
            tau_cmd: the logged commands ``(N, nv)`` [N, N·m] (``SimulationResult.tau_cmd``).
            dt_control: the control period [s]; substeps: plant steps per control period.
            every: control steps per logged row (each row's command held that long).
            plant, q, v: for fins and propellers, whose force depends on the flow: the plant
                (its current) and the logged states ``(N, nq)``, ``(N, nv)``, each row's flow
                held over its row (exact for ``every = substeps = 1``).

        Raises:
            InvalidParameterError: fins or propellers without ``plant``, ``q`` and ``v``.
        """
        cmds = np.asarray(tau_cmd, dtype=float)
        if cmds.ndim != 2 or cmds.shape[1] != self.nv:
            raise DimensionError("tau_cmd", cmds.shape, (-1, self.nv))
        states = None
        if self.flow:
            if plant is None or q is None or v is None:
                raise InvalidParameterError(
                    "plant/q/v", None, "the plant and the logged states (fins and propellers "
                    "make a force that depends on the flow)",
                )  # fmt: skip
            qs, vs = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
            if len(qs) != len(cmds) or len(vs) != len(cmds):
                raise DimensionError("q/v", (len(qs), len(vs)), (len(cmds), len(cmds)))
            states = (qs, vs)
        replay = copy.deepcopy(self)
        replay.reset()
        h = dt_control / substeps
        peak = np.zeros(len(self.models))
        saturated = 0
        lo, hi = replay.allocator.lower, replay.allocator.upper  # a fin's follow the flow
        for k, row in enumerate(cmds):
            if states is not None:
                replay.observe(plant, states[0][k], states[1][k], k * every * dt_control)  # type: ignore[arg-type]
            for _ in range(every * substeps):
                replay.step(row, h)
                np.maximum(peak, np.abs(replay.outputs), out=peak)
            f = replay.allocated  # allocated once per command, as in the loop
            if np.any((f <= lo) & np.isfinite(lo)) or np.any((f >= hi) & np.isfinite(hi)):
                saturated += every
        total = len(cmds) * every
        return {
            "peak_output": dict(zip(self.names, peak.tolist(), strict=True)),
            "saturated_s": saturated * dt_control,
            "saturated_share": saturated / total if total else 0.0,
        }

    def describe(self) -> str:
        return (
            f"{len(self.models)} actuators through allocation (rank {self.allocator.rank} of "
            f"{self.nv}): "
            + ", ".join(
                f"{n} ({type(m).__name__})" for n, m in zip(self.names, self.models, strict=True)
            )
        )
