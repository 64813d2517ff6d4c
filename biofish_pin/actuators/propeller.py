r"""A torpedo AUV's propeller: thrust and shaft torque from its speed and the advance speed.

The propeller of diameter :math:`D` [m] turns at :math:`n` [rev/s] (commanded in rpm) and
advances at :math:`V_a = (1 - w)\,U` [m/s] (:math:`w`: the wake fraction). Its thrust and
torque coefficients are linear in the advance ratio :math:`J_a = V_a/(nD)` between
:math:`(0, K_{T0}, K_{Q0})` and a design point :math:`(J_{max}, K_{T,max}, K_{Q,max})` (a
Wageningen B-series fit; Fossen 2021, §9.1; ``remus100.py`` of the Python Vehicle Simulator):

.. math::
   X = \rho D^4\big(K_{T0}|n|n + \tfrac{K_{T,max} - K_{T0}}{J_{max}}\tfrac{V_a}{D}|n|\big),
   \quad
   K = \rho D^5\big(K_{Q0}|n|n + \tfrac{K_{Q,max} - K_{Q0}}{J_{max}}\tfrac{V_a}{D}|n|\big)

for :math:`n > 0`, and the bollard values :math:`\rho D^4 K_{T0}|n|n`, :math:`\rho D^5
K_{Q0}|n|n` in reverse. The hull sees the net thrust :math:`(1 - t)X` along the shaft axis
(:math:`t`: the thrust deduction) and the roll moment :math:`c_Q K` about it (PVS scales its
torque by :math:`c_Q = 0.1` to match experiments). The shaft speed follows its command through
a first-order lag of time constant :math:`T_n` within :math:`\pm n_{max}`.

:math:`U` is the speed through the water along the shaft (``advance="axial"``, the textbook
advance speed) or the vehicle's whole speed :math:`|\nu_{1:3}|` (``"speed"``, PVS's choice).
The allocated output is the net thrust [N]; its range follows :math:`V_a`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from .._validation import check_finite, check_positive
from ..exceptions import InvalidParameterError
from .flow import FlowModel
from .thrusters import _lag

#: How the advance speed is read: the water along the shaft, or PVS's whole vehicle speed.
ADVANCES = ("axial", "speed")


class Propeller(FlowModel):
    """A propeller with a linear :math:`K_T(J_a)`, :math:`K_Q(J_a)` (module docstring).

    Args:
        diameter: :math:`D` [m].
        kt0, kq0: thrust and torque coefficients at :math:`J_a = 0` [-].
        kt_max, kq_max: the coefficients at :math:`J_a = J_{max}` [-].
        j_max: :math:`J_{max}` [-].
        max_rpm: :math:`n_{max}` [rpm].
        position, axis: the shaft's point [m] and forward axis in the base frame.
        thrust_deduction: :math:`t` [-]; wake_fraction: :math:`w` [-].
        torque_factor: :math:`c_Q` [-], the share of the shaft torque the hull feels.
        time_constant: :math:`T_n` [s].
        fluid_density: :math:`\\rho` [kg/m³].
        advance: ``"axial"`` or ``"speed"`` (module docstring).

    Attributes:
        rpm: the shaft speed now [rpm].
    """

    def __init__(
        self,
        diameter: float,
        kt0: float,
        kq0: float,
        kt_max: float,
        kq_max: float,
        j_max: float,
        max_rpm: float,
        position: ArrayLike = (0.0, 0.0, 0.0),
        axis: ArrayLike = (1.0, 0.0, 0.0),
        thrust_deduction: float = 0.0,
        wake_fraction: float = 0.0,
        torque_factor: float = 1.0,
        time_constant: float = 0.0,
        fluid_density: float = 1000.0,
        advance: str = "axial",
    ) -> None:
        super().__init__(position, axis)
        self.diameter = check_positive("diameter", diameter)
        self.kt0, self.kq0 = check_positive("kt0", kt0), check_positive("kq0", kq0)
        self.kt_max = float(check_finite("kt_max", kt_max))
        self.kq_max = float(check_finite("kq_max", kq_max))
        self.j_max = check_positive("j_max", j_max)
        self.max_rpm = check_positive("max_rpm", max_rpm)
        for name, x in (("thrust_deduction", thrust_deduction), ("wake_fraction", wake_fraction)):
            if not 0.0 <= check_finite(name, x) < 1.0:
                raise InvalidParameterError(name, x, "a fraction in [0, 1)")
        self.thrust_deduction, self.wake_fraction = float(thrust_deduction), float(wake_fraction)
        self.torque_factor = float(check_finite("torque_factor", torque_factor))
        self.time_constant = check_positive("time_constant", time_constant, allow_zero=True)
        self.fluid_density = check_positive("fluid_density", fluid_density)
        if advance not in ADVANCES:
            raise InvalidParameterError("advance", advance, f"one of {ADVANCES}")
        self.advance = advance
        self.reset()

    def reset(self) -> None:
        self.rpm = 0.0
        self.nu = np.zeros(6)
        self.nu_r = np.zeros(6)
        self.update_range()

    @property
    def advance_speed(self) -> float:
        """:math:`V_a` [m/s] in the flow last handed over."""
        if self.advance == "speed":
            u = self.nu[:3]
            speed = math.sqrt(float(u @ u))
        else:
            speed = float(self.nu_r[:3] @ self.axis)
        return (1.0 - self.wake_fraction) * speed

    def _coefficients(self, power: int, c0: float, c_max: float, rpm: float) -> float:
        n = rpm / 60.0
        scale = self.fluid_density * self.diameter**power
        if n > 0.0:
            slope = (c_max - c0) / self.j_max * self.advance_speed / self.diameter
            return scale * (c0 * abs(n) * n + slope * abs(n))
        return scale * c0 * abs(n) * n

    def thrust(self, rpm: float) -> float:
        """:math:`X` [N] at ``rpm`` in the flow now."""
        return self._coefficients(4, self.kt0, self.kt_max, rpm)

    def torque(self, rpm: float) -> float:
        """:math:`K` [N·m] at ``rpm`` in the flow now."""
        return self._coefficients(5, self.kq0, self.kq_max, rpm)

    def update_range(self) -> None:
        net = 1.0 - self.thrust_deduction
        self.min_output = net * self.thrust(-self.max_rpm)
        self.max_output = max(net * self.thrust(self.max_rpm), 0.0)

    def command_for(self, output: float) -> float:
        """The shaft speed [rpm] whose net thrust is ``output`` [N] in the flow now (the
        larger root forward, where thrust grows with speed; clipped to :math:`\\pm n_{max}`)."""
        x = min(max(output, self.min_output), self.max_output) / (1.0 - self.thrust_deduction)
        a = self.fluid_density * self.diameter**4 * self.kt0  # X = a n|n| + b |n| for n > 0
        if x < 0.0:
            n = -math.sqrt(-x / a)
        else:
            b = (
                self.fluid_density * self.diameter**4 * (self.kt_max - self.kt0) / self.j_max
                * self.advance_speed / self.diameter
            )  # fmt: skip
            n = (-b + math.sqrt(b * b + 4.0 * a * x)) / (2.0 * a)
        return min(max(60.0 * n, -self.max_rpm), self.max_rpm)

    def step(self, command: float, h: float) -> float:
        target = min(max(command, -self.max_rpm), self.max_rpm)
        self.rpm = _lag(self.rpm, target, h, self.time_constant)
        return (1.0 - self.thrust_deduction) * self.thrust(self.rpm)

    def wrench(self) -> np.ndarray:
        out = self.point_wrench((1.0 - self.thrust_deduction) * self.thrust(self.rpm) * self.axis)
        out[3:] += self.torque_factor * self.torque(self.rpm) * self.axis
        return out

    def __repr__(self) -> str:
        return f"Propeller(D={self.diameter:g} m, n_max={self.max_rpm:g} rpm, {self.advance})"
