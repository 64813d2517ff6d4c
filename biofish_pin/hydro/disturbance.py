r"""The paper's external disturbance on the six base coordinates.

The paper (§V) writes :math:`M\ddot q + C\dot q + g + d = \tau` with

.. math::  d = -0.3\,x - 0.3\,\mathrm{sign}(x) + 0.3\sin(0.3\,t),
   \qquad x\in\mathbb R^6 \text{ "the system states"},

per base coordinate in the paper's order (x, y, z, φ, θ, ψ).  The paper does not
say whether :math:`x` means positions or velocities, so :class:`PaperDisturbance`
takes ``state="position"`` (default) or ``state="velocity"``.  The default is
positions because :math:`x\in\mathbb R^6` has the dimension of the base pose
(the velocity-state vector of a second-order system would be 12-dimensional
with the positions), and this is the reading under which the CTC-PD
instability argument of the reproduction issue (0.3 N·m/rad against the PD
stiffness) is made.

:math:`d` is on the left-hand side, so the force on the vehicle is :math:`-d`.  For
the Euler root it is applied directly to the base coordinates; for the
free-flyer it is mapped to the base twist by the power-preserving
:math:`Q_\nu = J(\eta)^T Q_\eta`, :math:`J = \mathrm{blockdiag}(R, T(\Theta))`.
The disturbance is not part of any nominal model.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .. import _kernels
from .._validation import check_finite, check_positive
from ..exceptions import InvalidParameterError
from ..model import is_euler_root
from .base import ForceModel
from .context import FluidContext

STATES = ("position", "velocity")


class PaperDisturbance(ForceModel):
    """:math:`d = -k_1 x - k_2\\,\\mathrm{sign}(x) + k_3 \\sin(\\omega t)` on the base.

    Args:
        state: which state ``x`` is: ``"position"`` (base pose in paper order,
            [m] and [rad]) or ``"velocity"`` (its rate).
        linear: :math:`k_1` (0.3 in the paper) [N/m or N·m/rad per unit of x].
        coulomb: :math:`k_2` (0.3) [N, N·m].
        amplitude: :math:`k_3` (0.3) [N, N·m].
        frequency: :math:`\\omega` (0.3) [rad/s].
    """

    def __init__(
        self,
        state: str = "position",
        linear: float = 0.3,
        coulomb: float = 0.3,
        amplitude: float = 0.3,
        frequency: float = 0.3,
    ) -> None:
        if state not in STATES:
            raise InvalidParameterError("state", state, f"one of {STATES}")
        self.state = state
        self.linear = check_finite("linear", linear)
        self.coulomb = check_finite("coulomb", coulomb)
        self.amplitude = check_finite("amplitude", amplitude)
        self.frequency = check_positive("frequency", frequency, allow_zero=True)
        self.enabled = True

    def paper_d(self, x: np.ndarray, t: float) -> np.ndarray:
        """:math:`d` in paper coordinates for state ``x`` (6,) at time ``t`` [s]."""
        return (
            -self.linear * x
            - self.coulomb * np.sign(x)
            + self.amplitude * np.sin(self.frequency * t)
        )

    def force(self, ctx: FluidContext, t: float) -> np.ndarray:
        model, q, v = ctx.model, ctx.q, ctx.v
        if is_euler_root(model):
            # d is the same function of each coordinate, so the permutation between the
            # model's order and the paper's (PAPER_ORDER) commutes with it
            x = q if self.state == "position" else v
            return _kernels.paper_disturbance_base(
                x, self.linear, self.coulomb, self.amplitude, self.frequency, float(t), model.nv
            )
        R = pin.Quaternion(q[3:7]).toRotationMatrix()
        rpy = pin.rpy.matrixToRpy(R)
        if self.state == "position":
            x = np.concatenate([q[:3], rpy])
        else:
            rates = pin.rpy.computeRpyJacobianInverse(rpy, pin.LOCAL) @ v[3:6]
            x = np.concatenate([R @ v[:3], rates])
        Q_eta = -self.paper_d(x, t)
        out = np.zeros(model.nv)
        out[:3] = R.T @ Q_eta[:3]
        out[3:6] = pin.rpy.computeRpyJacobianInverse(rpy, pin.LOCAL).T @ Q_eta[3:]
        return out

    def scaled(self, s: float) -> PaperDisturbance:
        """The disturbance is unknown to the controller; scaling keeps it unchanged."""
        return self

    def __repr__(self) -> str:
        return f"PaperDisturbance(state={self.state!r})"
