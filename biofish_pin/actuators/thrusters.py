r"""Thrust models: one actuator's command, its dynamics and the force it produces.

A :class:`ThrustModel` turns the output an allocator asks for (a thrust [N], or a joint torque
[N·m]) into the command that gives it at steady state (:meth:`~ThrustModel.command_for`), and
then, plant step by plant step, that command into what the actuator actually produces
(:meth:`~ThrustModel.step`), through its dynamics and limits:

* :class:`QuadraticThruster` (gz-sim's Thruster system): a thrust command, clipped to
  ``[min_command, max_command]``, sets the rotor's target speed
  :math:`\omega_c = \mathrm{sign}(T_c)\sqrt{|T_c|/(C_T\rho D^4)}`; the rotor follows it with a
  first-order lag of time constant :math:`T_r`, integrated exactly over a step of :math:`h`,
  :math:`\omega \leftarrow \omega_c + e^{-h/T_r}(\omega - \omega_c)`; the thrust is
  :math:`C_T\rho D^4\,\omega|\omega|` [N].
* :class:`CurveThruster` (a measured curve): the command is the normalised pulse width
  :math:`u \in [-1, 1]` (:math:`u = (\mathrm{PWM} - 1500\,\mu s)/400\,\mu s`), the thrust a
  monotone piecewise-linear curve :math:`F(u)` through the measured points, forward and reverse
  asymmetric, with the ESC's dead band; the command reaches the motor through a first-order lag.
  :data:`T200_16V` is the Blue Robotics T200 at 16 V.
* :class:`JointMotorModel`: a joint's torque passed through within its effort limit.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np

from .._validation import check_finite, check_positive
from ..exceptions import InvalidParameterError

#: One kilogram-force [N] (the T200 data sheet gives thrust in kgf).
KGF = 9.80665

#: The Blue Robotics T200 at 16 V: (pulse width [µs], thrust [kgf]) of the published bollard
#: data (Blue Robotics, "T200 Public Performance Data 10-20 V", September 2019, sheet 16 V):
#: full reverse and forward, the points at 1300, 1460, 1540 and 1700 µs, and the Basic ESC's
#: ±25 µs dead band around 1500 µs (docs/vehicles.md).
T200_16V = (
    (1100.0, -4.07),
    (1300.0, -1.437887),
    (1460.0, -0.068039),
    (1475.0, 0.0),
    (1525.0, 0.0),
    (1540.0, 0.077111),
    (1700.0, 1.823440),
    (1900.0, 5.25),
)


def _lag(value: float, target: float, h: float, time_constant: float) -> float:
    """A first-order lag of ``time_constant`` [s] moved exactly over a step ``h`` [s]."""
    if time_constant <= 0.0:
        return target
    return target + math.exp(-h / time_constant) * (value - target)


class ThrustModel(ABC):
    """One actuator's command → output dynamics (module docstring).

    Attributes:
        min_output, max_output: the most negative and the largest output at steady state
            [N, or N·m for a joint motor].
    """

    min_output: float
    max_output: float

    #: True for a model whose force depends on the water flowing past it (a fin, a propeller,
    #: :mod:`biofish_pin.actuators.flow`): before each plant step the actuator hands it the
    #: floating base's twist (``set_flow``), its output range follows the flow, and the
    #: generalized force it makes is its full ``wrench()`` (lift and drag, thrust and torque).
    flow_dependent: bool = False

    @abstractmethod
    def reset(self) -> None:
        """Start at rest (zero output)."""

    def command_for(self, output: float) -> float:
        """The command whose steady output is ``output`` (clipped to the achievable range);
        here the output itself, for a model commanded in its own unit."""
        return min(max(output, self.min_output), self.max_output)

    @abstractmethod
    def step(self, command: float, h: float) -> float:
        """The output over the next plant step of ``h`` [s] under ``command``."""


class JointMotorModel(ThrustModel):
    """A joint's torque within ``±effort`` [N·m] (or [N] on a prismatic joint); the command is
    the torque itself."""

    def __init__(self, effort: float = math.inf) -> None:
        self.max_output = check_positive("effort", effort)
        self.min_output = -self.max_output
        self.reset()

    def reset(self) -> None:
        self.output = 0.0

    def step(self, command: float, h: float) -> float:
        self.output = self.command_for(command)
        return self.output


class QuadraticThruster(ThrustModel):
    """gz-sim's thruster (module docstring).

    Args:
        thrust_coefficient: :math:`C_T` [-].
        propeller_diameter: :math:`D` [m].
        fluid_density: :math:`\\rho` [kg/m³].
        time_constant: the rotor's :math:`T_r` [s] (0: the rotor follows at once).
        min_command, max_command: the thrust command's limits [N].
    """

    def __init__(
        self,
        thrust_coefficient: float,
        propeller_diameter: float,
        fluid_density: float = 1000.0,
        time_constant: float = 0.0,
        min_command: float = -1000.0,
        max_command: float = 1000.0,
    ) -> None:
        self.k = (
            check_positive("thrust_coefficient", thrust_coefficient)
            * check_positive("fluid_density", fluid_density)
            * check_positive("propeller_diameter", propeller_diameter) ** 4
        )
        self.time_constant = check_positive("time_constant", time_constant, allow_zero=True)
        lo, hi = check_finite("min_command", min_command), check_finite("max_command", max_command)
        if not lo <= 0.0 <= hi or lo == hi:
            raise InvalidParameterError(
                "min_command/max_command", (min_command, max_command), "min <= 0 <= max, min < max"
            )
        self.min_output, self.max_output = float(lo), float(hi)
        self.reset()

    def reset(self) -> None:
        self.omega = 0.0  # rotor speed [rad/s]

    def rotor_speed(self, thrust: float) -> float:
        """The rotor speed [rad/s] whose thrust is ``thrust`` [N]."""
        return math.copysign(math.sqrt(abs(thrust) / self.k), thrust)

    def step(self, command: float, h: float) -> float:
        target = self.rotor_speed(self.command_for(command))
        self.omega = _lag(self.omega, target, h, self.time_constant)
        return self.k * self.omega * abs(self.omega)


class CurveThruster(ThrustModel):
    """A measured thrust curve (module docstring).

    Args:
        points: ``(pulse width [µs], thrust [kgf])`` pairs, increasing in both (flat only in
            the dead band at zero thrust); default the T200 at 16 V (:data:`T200_16V`).
        time_constant: the motor's first-order lag on the command [s].
        neutral, span: the pulse width of zero command and of a unit command [µs].
    """

    def __init__(
        self,
        points: tuple[tuple[float, float], ...] = T200_16V,
        time_constant: float = 0.0,
        neutral: float = 1500.0,
        span: float = 400.0,
    ) -> None:
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2 or not np.isfinite(pts).all():
            raise InvalidParameterError("points", points, "(pulse width, thrust) pairs")
        if np.any(np.diff(pts[:, 0]) <= 0) or np.any(np.diff(pts[:, 1]) < 0):
            raise InvalidParameterError(
                "points", points, "pulse widths increasing and thrust never decreasing"
            )
        self.u = (pts[:, 0] - check_finite("neutral", neutral)) / check_positive("span", span)
        self.thrust = pts[:, 1] * KGF
        if not (self.thrust[0] < 0.0 < self.thrust[-1]):
            raise InvalidParameterError("points", points, "reverse and forward thrust")
        self.time_constant = check_positive("time_constant", time_constant, allow_zero=True)
        self.min_output, self.max_output = float(self.thrust[0]), float(self.thrust[-1])
        # the inverse on each side of zero thrust (the dead band is never commanded)
        zero = self.u[self.thrust == 0.0]
        pos, neg = self.thrust > 0.0, self.thrust < 0.0
        self.inverse_positive = (
            np.r_[0.0, self.thrust[pos]],
            np.r_[zero.max() if zero.size else 0.0, self.u[pos]],
        )
        self.inverse_negative = (
            np.r_[self.thrust[neg], 0.0],
            np.r_[self.u[neg], zero.min() if zero.size else 0.0],
        )
        self.reset()

    def reset(self) -> None:
        self.command = 0.0  # the lagged command reaching the motor

    def curve(self, u: float) -> float:
        """The steady thrust [N] of command ``u`` (clipped to the measured range)."""
        return float(np.interp(u, self.u, self.thrust))

    def command_for(self, output: float) -> float:
        """The command of thrust ``output`` [N]: 0 for zero thrust, else the curve inverted on
        the side of its sign (the dead band is never commanded)."""
        f = min(max(output, self.min_output), self.max_output)
        if f == 0.0:
            return 0.0
        thrust, u = self.inverse_positive if f > 0.0 else self.inverse_negative
        return float(np.interp(f, thrust, u))

    def step(self, command: float, h: float) -> float:
        self.command = _lag(self.command, min(max(command, -1.0), 1.0), h, self.time_constant)
        return self.curve(self.command)
