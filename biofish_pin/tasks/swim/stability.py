r"""Linear stability of a plant about a steady motion, on the configuration manifold.

:func:`growth_rates` linearizes the plant's flow over a short horizon :math:`h`. It uses the
semi-implicit Euler map :math:`\Phi_h`, with perturbations taken in the tangent space
(``pinocchio.integrate`` / ``pinocchio.difference``). Each eigenvalue :math:`\mu` of the
Jacobian gives the growth rate :math:`\ln|\mu| / h` [1/s] and the frequency
:math:`|\arg\mu| / h` [rad/s].

:func:`towed_trim` finds the steady towed motion of a rigid body pulled along its own x axis
by a constant force :math:`F` [N]. It solves for pitch θ [rad], surge u and heave w [m/s] at
which the surge, heave and pitch accelerations vanish. :func:`rigid_fish` is the fish with its
tail joints locked straight (``pinocchio.buildReducedModel``), a free-flyer rigid body of
nq = 7, nv = 6.

``docs/physics.md`` §12c applies both to the towed fish. The Munk moment of the added mass
makes straight towed motion pitch–heave unstable above about 1.05 body lengths/s: first an
oscillatory mode, then a real divergence from 1.33 body lengths/s.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..._validation import check_positive
from ...exceptions import InvalidParameterError
from ...plant import Plant
from ...vehicles.fish import TAIL_JOINTS, load


def rigid_fish(length: float | None = None) -> pin.RobotWrapper:
    """The free-flyer fish with both tail joints locked straight: a rigid body (nq 7, nv 6)
    with the same links, frames and inertias."""
    full = load(root="freeflyer") if length is None else load(root="freeflyer", length=length)
    model = full.model
    ids = [model.getJointId(name) for name in TAIL_JOINTS]
    return pin.RobotWrapper(pin.buildReducedModel(model, ids, pin.neutral(model)))


def _flow(
    plant: Plant, q: np.ndarray, v: np.ndarray, tau: np.ndarray, dt: float, n: int
) -> tuple[np.ndarray, np.ndarray]:
    model = plant.model
    for _ in range(n):
        v = v + dt * plant.dynamics(q, v, tau, 0.0)
        q = pin.integrate(model, q, v * dt)
    return q, v


class Modes(NamedTuple):
    """Eigen-analysis of the linearized flow.

    Attributes:
        rates: growth rates [1/s], one per eigenvalue (> 0: unstable).
        frequencies: angular frequencies [rad/s] (0: a real mode).
        vectors: eigenvectors, columns over ``(δq tangent, δv)``.
    """

    rates: np.ndarray
    frequencies: np.ndarray
    vectors: np.ndarray

    @property
    def max_rate(self) -> float:
        """The largest growth rate [1/s]."""
        return float(self.rates.max())


def growth_rates(
    plant: Plant,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    *,
    horizon: float = 0.02,
    dt: float = 1e-3,
    eps: float = 1e-6,
) -> Modes:
    """The modes of ``plant`` linearized about ``(q, v)`` under the constant ``tau``.

    Central differences of the ``horizon`` [s] flow (semi-implicit Euler steps of ``dt``
    [s]) with tangent perturbations of size ``eps``.  A neutral direction of the motion
    (a translation, a yaw) has rate 0.
    """
    horizon, dt = check_positive("horizon", horizon), check_positive("dt", dt)
    n = max(1, round(horizon / dt))
    model = plant.model
    tau = np.asarray(tau, dtype=float)
    q1, _ = _flow(plant, q, v, tau, dt, n)
    dim = 2 * model.nv
    J = np.zeros((dim, dim))
    for j in range(dim):
        d = np.zeros(dim)
        d[j] = eps
        qp, vp = _flow(plant, pin.integrate(model, q, d[: model.nv]), v + d[model.nv :], tau, dt, n)
        qm, vm = _flow(
            plant, pin.integrate(model, q, -d[: model.nv]), v - d[model.nv :], tau, dt, n
        )
        J[: model.nv, j] = pin.difference(model, q1, qp) - pin.difference(model, q1, qm)
        J[model.nv :, j] = vp - vm
    J /= 2.0 * eps
    mu, vectors = np.linalg.eig(J)
    h = n * dt
    return Modes(np.log(np.abs(mu)) / h, np.abs(np.angle(mu)) / h, vectors)


class Trim(NamedTuple):
    """A steady towed motion: pitch [rad], body-frame surge and heave speeds [m/s]."""

    pitch: float
    u: float
    w: float

    def state(self, model: pin.Model) -> tuple[np.ndarray, np.ndarray]:
        """The free-flyer ``(q, v)`` of the trim (at the origin)."""
        q = pin.neutral(model)
        q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(0.0, self.pitch, 0.0)).coeffs()
        v = np.zeros(model.nv)
        v[0], v[2] = self.u, self.w
        return q, v


def tow_torque(model: pin.Model, force: float) -> np.ndarray:
    """The generalized force of a pull ``force`` [N] along the head's x axis."""
    tau = np.zeros(model.nv)
    tau[0] = force
    return tau


def towed_trim(plant: Plant, force: float, guess: Trim | None = None) -> Trim:
    """The steady towed motion of a free-flyer rigid ``plant`` pulled by ``force`` [N].

    Raises:
        InvalidParameterError: a root that is not a free flyer, or Newton's method did not
            converge.
    """
    model = plant.model
    if model.joints[1].shortname() != "JointModelFreeFlyer" or model.nv != 6:
        raise InvalidParameterError("plant", model.name, "a free-flyer rigid body (rigid_fish)")
    force = check_positive("force", force)
    tau = tow_torque(model, force)
    x = np.array(guess if guess is not None else (0.0, 0.1, 0.0), dtype=float)

    def residual(y: np.ndarray) -> np.ndarray:
        q, v = Trim(*y).state(model)
        a = plant.dynamics(q, v, tau, 0.0)
        return np.array([a[0], a[2], a[4]])

    for _ in range(60):
        r = residual(x)
        if np.abs(r).max() < 1e-12:
            return Trim(*map(float, x))
        J = np.zeros((3, 3))
        for j in range(3):
            d = np.zeros(3)
            d[j] = 1e-7
            J[:, j] = (residual(x + d) - residual(x - d)) / 2e-7
        x = x - np.linalg.solve(J, r)
    raise InvalidParameterError("force", force, "a pull with a steady towed motion (no trim found)")
