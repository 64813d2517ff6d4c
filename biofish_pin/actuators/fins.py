r"""A control fin (rudder, stern plane) in Fossen's form.

A fin of area :math:`A` [m²] and lift slope :math:`C_{L\delta}` [1/rad] at its centre of pressure
:math:`p`, with chord axis :math:`c` and lift axis :math:`n`, meets the water at the velocity
:math:`u_f` and the speed :math:`U_f^2 = (u_f\cdot c)^2 + (u_f\cdot n)^2` in its plane, and
makes the lift :math:`L = \tfrac12\rho U_f^2 A C_{L\delta}\,\alpha` along :math:`n` and the
drag :math:`\tfrac12\rho U_f^2 A C_{L\delta}\,\alpha^2` against :math:`c`, at the angle

* ``flow="local"`` (the default): :math:`u_f = \nu_r + \omega\times p`, the water's velocity
  at the fin, and :math:`\alpha = \delta - \operatorname{atan2}(u_f\cdot n, u_f\cdot c)`: the
  deflection less the flow's own incidence, so a fin also steadies the hull it sits on (a
  sideslipping hull's tail fin pushes its tail downstream);
* ``flow="body"`` (Fossen's REMUS 100: Fossen 2021, §8.4.2; ``remus100.py`` of the Python
  Vehicle Simulator): :math:`u_f = \nu_{r,1:3}`, the base's velocity, and :math:`\alpha =
  \delta` (for the rudder :math:`U_f` is PVS's :math:`U_{rh}`, for the stern planes
  :math:`U_{rv}`).

The deflection follows its command through a first-order lag of time constant
:math:`T_\delta`, integrated exactly over a step, within :math:`\pm\delta_{max}`.

The allocated output is the lift [N]; its range :math:`\tfrac12\rho U_f^2 A C_{L\delta}
(\pm\delta_{max} - \alpha_{flow})` follows the flow (a fin at rest in still water makes
nothing).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from .._validation import check_positive
from ..exceptions import InvalidParameterError
from .flow import FlowModel, unit_vector
from .thrusters import _lag

#: Where a fin reads the flow: the water at the fin with its incidence, or the base's velocity.
FIN_FLOWS = ("local", "body")


class ControlFin(FlowModel):
    """A rudder or a stern plane (module docstring).

    Args:
        area: :math:`A` [m²].
        lift_slope: :math:`C_{L\\delta}` [1/rad].
        position: the centre of pressure in the base frame [m].
        lift_axis: :math:`n`, the direction of the lift of a positive deflection.
        chord_axis: :math:`c`, the fin's forward chord direction (default the base's x).
        max_deflection: :math:`\\delta_{max}` [rad].
        time_constant: :math:`T_\\delta` [s] (0: the fin follows at once).
        fluid_density: :math:`\\rho` [kg/m³].
        flow: ``"local"`` or ``"body"`` (module docstring).

    Attributes:
        deflection: :math:`\\delta` now [rad].
    """

    def __init__(
        self,
        area: float,
        lift_slope: float,
        position: ArrayLike,
        lift_axis: ArrayLike,
        chord_axis: ArrayLike = (1.0, 0.0, 0.0),
        max_deflection: float = math.radians(15.0),
        time_constant: float = 0.0,
        fluid_density: float = 1000.0,
        flow: str = "local",
    ) -> None:
        super().__init__(position, lift_axis)
        if flow not in FIN_FLOWS:
            raise InvalidParameterError("flow", flow, f"one of {FIN_FLOWS}")
        self.flow = flow
        self.chord = unit_vector("chord_axis", chord_axis)
        if abs(float(self.chord @ self.axis)) > 1e-9:
            raise InvalidParameterError(
                "chord_axis", chord_axis, "a direction at right angles to the lift axis"
            )
        self.area = check_positive("area", area)
        self.lift_slope = check_positive("lift_slope", lift_slope)
        self.max_deflection = check_positive("max_deflection", max_deflection)
        if self.max_deflection >= 0.5 * math.pi:
            raise InvalidParameterError("max_deflection", max_deflection, "an angle < pi/2 [rad]")
        self.time_constant = check_positive("time_constant", time_constant, allow_zero=True)
        self.fluid_density = check_positive("fluid_density", fluid_density)
        self.reset()

    def reset(self) -> None:
        self.deflection = 0.0
        self.nu = np.zeros(6)
        self.nu_r = np.zeros(6)
        self.update_range()

    def update_range(self) -> None:
        u = self.nu_r[:3]
        if self.flow == "local":
            u = u + np.cross(self.nu_r[3:], self.position)
        along, across = float(u @ self.chord), float(u @ self.axis)
        #: 1/2 rho U_f^2 A C_L,delta [N/rad], the lift per radian of angle of attack now
        self.gain = (
            0.5
            * self.fluid_density
            * (along * along + across * across)
            * self.area
            * (self.lift_slope)
        )
        #: the flow's own incidence [rad] (0 for flow="body")
        self.incidence = math.atan2(across, along) if self.flow == "local" and self.gain else 0.0
        self.min_output = self.gain * (-self.max_deflection - self.incidence)
        self.max_output = self.gain * (self.max_deflection - self.incidence)

    def command_for(self, output: float) -> float:
        """The deflection [rad] whose lift is ``output`` [N] in the flow now (0 in none)."""
        k = self.gain
        if k <= 0.0:
            return 0.0
        return min(max(output / k + self.incidence, -self.max_deflection), self.max_deflection)

    def step(self, command: float, h: float) -> float:
        target = min(max(command, -self.max_deflection), self.max_deflection)
        self.deflection = _lag(self.deflection, target, h, self.time_constant)
        return self.gain * (self.deflection - self.incidence)

    def wrench(self) -> np.ndarray:
        a = self.deflection - self.incidence
        k = self.gain
        return self.point_wrench(k * a * self.axis - k * a * a * self.chord)

    def __repr__(self) -> str:
        return (
            f"ControlFin(area={self.area:g} m², C_Lδ={self.lift_slope:g}/rad, "
            f"±{math.degrees(self.max_deflection):g}°)"
        )
