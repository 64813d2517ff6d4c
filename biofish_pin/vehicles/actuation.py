"""What a vehicle is driven and lifted by: joint motors, thrusters, lifting surfaces.

Each is a description with its pose on a link of the vehicle (numbers in SI units, vectors in
the link's frame); :meth:`biofish_pin.vehicles.Vehicle.actuator_matrix` maps the actuators'
outputs to generalized forces; their dynamics (rotor lag, thrust curves, allocation) are the
actuator layer's. Lifting surfaces (gz LiftDrag,
:class:`~biofish_pin.hydro.lift_drag.LiftDragSurface`) are passive force models of the water.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class JointMotor:
    """A motor on one joint of the description: its generalized force enters ``tau`` directly.

    Attributes:
        joint: the joint's name in the description.
        index: the joint's velocity index in the model (``idx_v``).
        effort: the joint's effort limit [N·m] (revolute) or [N] (prismatic); ``inf`` when the
            description gives none.
    """

    joint: str
    index: int
    effort: float


@dataclass(frozen=True)
class Thruster:
    """A gz-sim thruster: thrust :math:`C_T \\rho D^4 \\omega|\\omega|` along ``direction``.

    Attributes:
        joint: the propeller joint's name in the SDF.
        link: the link it pushes (the joint's parent).
        position: where it pushes, in the link frame [m].
        direction: the unit thrust axis, in the link frame.
        thrust_coefficient: C_T [-].
        propeller_diameter: D [m].
        fluid_density: ρ [kg/m³].
        min_command, max_command: the command limits (gz ``min_thrust_cmd``,
            ``max_thrust_cmd``) [N].
        model: its thrust model in :mod:`biofish_pin.actuators` (``"thruster"``: gz's
            quadratic rotor with the coefficients above; ``"t200"``: the measured T200 curve).
        time_constant: the rotor's (or motor's) first-order lag [s].
    """

    joint: str
    link: str
    position: np.ndarray
    direction: np.ndarray
    thrust_coefficient: float = 1.0
    propeller_diameter: float = 0.02
    fluid_density: float = 1000.0
    min_command: float = -1000.0
    max_command: float = 1000.0
    model: str = "thruster"
    time_constant: float = 0.0

    @property
    def frame(self) -> str:
        """The name of its operational frame in the model."""
        return f"{self.joint}_thruster"


@dataclass(frozen=True)
class FlowActuator:
    """A fin or a propeller on a link (:mod:`biofish_pin.actuators.flow`): its force depends on
    the flow past the vehicle.

    Attributes:
        joint: its name (a sidecar's ``name``; ``joint`` as for a :class:`Thruster`).
        kind: its model in :data:`biofish_pin.actuators` (``"fin"``, ``"propeller"``).
        link: the link it acts on.
        position: where it acts, in the link frame [m].
        axis: the direction of its allocated output in the link frame (a fin's lift for a
            positive deflection, a propeller's thrust).
        chord: a fin's forward chord direction (None: the link's x).
        params: the model's scalar parameters (the registry entry's ``params``).
    """

    joint: str
    kind: str
    link: str
    position: np.ndarray
    axis: np.ndarray
    chord: np.ndarray | None = None
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def frame(self) -> str:
        """The name of its operational frame in the model."""
        return f"{self.joint}_{self.kind}"
