r"""A torpedo AUV's autopilot references: course by line of sight, depth through pitch, speed.

A vehicle steered by a rudder and stern planes and pushed by a propeller commands three
directions: surge, pitch and yaw. :class:`DepthHeadingGuidance` turns a planar path, a depth and
a speed into a reference for those three, every guidance period, from the measured state
(Fossen 2021, §12.5 and §16.4: LOS for the course, a depth loop that asks for a pitch):

* the course :math:`\chi_d` of :class:`~biofish_pin.guidance.planar.LOSGuidance` on the path
  (integral LOS with ``integral_gain`` > 0), as the heading :math:`\psi_r = \chi_d`;
* the pitch :math:`\theta_r = \operatorname{sat}_{\theta_{max}}
  \arctan\big((z - z_d)/\Delta_z\big)` [rad] (z up, a positive pitch puts the nose down), the
  vertical LOS of lookahead :math:`\Delta_z` [m] toward the depth :math:`z_d`;
* the surge speed :math:`U` [m/s], with the reference's position moving ahead at :math:`U`
  along :math:`\psi_r, \theta_r` from the measured position (a law on surge velocity alone,
  :math:`K_P = 0` there, never sees a position error).

The roll reference is level; a law on the actuated directions (``TDEController(actuated=[0,
4, 5])`` on a free-flyer root) ignores the rest.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from .._validation import check_finite, check_positive
from ..exceptions import InvalidParameterError
from ..references.trajectories import StatefulReference
from .planar import LOSGuidance, Path


class DepthHeadingGuidance(StatefulReference):
    """Course, depth and speed references for a torpedo AUV (module docstring).

    Args:
        model: the vehicle's model (a free-flyer root).
        path: the planar path to follow.
        depth: :math:`z_d`, the world z to hold [m] (negative below the surface).
        speed: :math:`U` [m/s].
        lookahead: the LOS lookahead :math:`\\Delta` [m].
        depth_lookahead: :math:`\\Delta_z` [m].
        max_pitch: :math:`\\theta_{max}` [rad].
        integral_gain: integral LOS's :math:`\\sigma` (0: plain LOS).

    Attributes:
        los: the horizontal guidance (its progress ``s`` and integral state).
        log: one ``(t, psi_r, theta_r, cross_track)`` row per guidance update.
    """

    def __init__(
        self,
        model: pin.Model,
        path: Path,
        *,
        depth: float,
        speed: float,
        lookahead: float = 8.0,
        depth_lookahead: float = 10.0,
        max_pitch: float = math.radians(20.0),
        integral_gain: float = 0.0,
    ) -> None:
        if model.njoints < 2 or model.joints[1].shortname() != "JointModelFreeFlyer":
            raise InvalidParameterError("model", model.name, "a model on a free-flyer root")
        self.model = model
        self.depth = float(check_finite("depth", depth))
        self.speed = check_positive("speed", speed)
        self.depth_lookahead = check_positive("depth_lookahead", depth_lookahead)
        self.max_pitch = check_positive("max_pitch", max_pitch)
        if self.max_pitch >= 0.5 * math.pi:
            raise InvalidParameterError("max_pitch", max_pitch, "an angle < pi/2 [rad]")
        self.los = LOSGuidance(path, lookahead, integral_gain)
        self.reset()

    def reset(self) -> None:
        self.los.s, self.los.y_int = 0.0, 0.0
        self.log: list[tuple[float, float, float, float]] = []

    def segment(
        self, t: float, q: np.ndarray, v: np.ndarray, n: int, dt: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        chi, point = self.los.update(q[:2], n * dt)
        theta = math.atan((float(q[2]) - self.depth) / self.depth_lookahead)
        theta = min(max(theta, -self.max_pitch), self.max_pitch)
        R = pin.rpy.rpyToMatrix(0.0, theta, chi)
        self.log.append((t, chi, theta, point.e))
        nv = self.model.nv
        Q = np.tile(pin.neutral(self.model), (n, 1))
        Q[:, 3:7] = pin.Quaternion(R).coeffs()
        ahead = np.arange(n)[:, None] * (dt * self.speed) * R[:, 0][None, :]
        Q[:, :3] = q[:3] + ahead
        V = np.zeros((n, nv))
        V[:, 0] = self.speed
        return Q, V, np.zeros((n, nv))
