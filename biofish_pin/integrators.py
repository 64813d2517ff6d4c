r"""Fixed-step integrators on the configuration manifold.

Both take the plant's forward dynamics ``f(q, v, tau, t) -> a`` and advance
``(q, v)`` by ``dt`` [s] under a constant (zero-order-hold) ``tau``.
Configurations are moved with :func:`pinocchio.integrate`, so the free-flyer's
quaternion stays on SE(3).

``semi_implicit``
    symplectic (semi-implicit) Euler: :math:`v^+ = v + a\,dt`,
    :math:`q^+ = q \oplus v^+ dt`; one dynamics evaluation per step.
``rk4``
    fourth-order Runge–Kutta–Munthe-Kaas (RKMK4) on the configuration Lie group;
    four evaluations per step.  The configuration is written
    :math:`q(t) = q_0 \oplus \theta(t)` with :math:`\theta` in the tangent
    space at the step's start, and classical RK4 integrates
    :math:`\dot\theta = \mathrm{dexp}^{-1}_{\theta}\,v`, :math:`\dot v = a`.
    :math:`\mathrm{dexp}_\theta` is Pinocchio's ``dIntegrate`` with respect
    to the tangent argument (the right Jacobian of :math:`q_0 \oplus \theta`,
    which maps :math:`\dot\theta` to the velocity at :math:`q(t)` in its own
    frame), so its inverse is an exact linear solve, not a truncated series.
    On vector-space configurations (the Euler root) it is the identity and the
    scheme is classical RK4.  Summing the stage velocities in the tangent space
    at ``q`` without that correction is only second order on SE(3).

References: H. Munthe-Kaas, "High order Runge–Kutta methods on manifolds",
Appl. Numer. Math. 29 (1999) 115–127; E. Hairer, C. Lubich, G. Wanner,
*Geometric Numerical Integration*, 2nd ed., Springer 2006, §IV.8.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from .exceptions import InvalidParameterError, SimulationDiverged

if TYPE_CHECKING:
    from .plant import Plant

Dynamics = Callable[[np.ndarray, np.ndarray, np.ndarray, float], np.ndarray]

INTEGRATORS = ("semi_implicit", "rk4")


def semi_implicit_step(
    model: pin.Model,
    f: Dynamics,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    t: float,
    dt: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One symplectic-Euler step; returns ``(q_next, v_next, a)``."""
    a = f(q, v, tau, t)
    v_next = v + dt * a
    return pin.integrate(model, q, dt * v_next), v_next, a


def dexp_inv(model: pin.Model, q: np.ndarray, theta: np.ndarray, w: np.ndarray) -> np.ndarray:
    r""":math:`\mathrm{dexp}^{-1}_\theta w`: the :math:`\dot\theta` that moves
    :math:`q \oplus \theta` with velocity ``w`` (expressed at :math:`q \oplus \theta`)."""
    if model.nq == model.nv:
        return w
    J = pin.dIntegrate(model, q, theta, pin.ArgumentPosition.ARG1)
    return np.linalg.solve(J, w)


def rk4_step(
    model: pin.Model,
    f: Dynamics,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    t: float,
    dt: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One RKMK4 step on the configuration group; returns ``(q_next, v_next, a)``.

    ``a`` is the step's mean acceleration ``(v_next - v) / dt``.
    """
    h = 0.5 * dt
    a1 = f(q, v, tau, t)
    k1 = v
    th2 = h * k1
    v2 = v + h * a1
    a2 = f(pin.integrate(model, q, th2), v2, tau, t + h)
    k2 = dexp_inv(model, q, th2, v2)
    th3 = h * k2
    v3 = v + h * a2
    a3 = f(pin.integrate(model, q, th3), v3, tau, t + h)
    k3 = dexp_inv(model, q, th3, v3)
    th4 = dt * k3
    v4 = v + dt * a3
    a4 = f(pin.integrate(model, q, th4), v4, tau, t + dt)
    k4 = dexp_inv(model, q, th4, v4)
    theta = (k1 + 2.0 * k2 + 2.0 * k3 + k4) * (dt / 6.0)
    a = (a1 + 2.0 * a2 + 2.0 * a3 + a4) / 6.0
    return pin.integrate(model, q, theta), v + dt * a, a


def get_integrator(name: str) -> Callable[..., tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The step function called ``name`` (one of :data:`INTEGRATORS`)."""
    if name == "semi_implicit":
        return semi_implicit_step
    if name == "rk4":
        return rk4_step
    raise InvalidParameterError("integrator", name, f"one of {INTEGRATORS}")


def integrate_open_loop(
    plant: Plant,
    q0: ArrayLike,
    v0: ArrayLike,
    duration: float,
    dt: float,
    tau: ArrayLike | Callable[[float], ArrayLike] | None = None,
    integrator: str = "rk4",
    t0: float = 0.0,
    callback: Callable[[float, np.ndarray, np.ndarray], object] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Integrate the plant under a constant or time-varying torque; return ``(t, q, v)``.

    Raises:
        SimulationDiverged: the state became non-finite, or the step failed numerically on a
            state still finite but blowing up (a singular ``dexp`` inverse of RKMK4 near 1e74);
            its ``result`` is ``(t, q, v)`` up to the last good sample.

    Args:
        plant: a :class:`~biofish_pin.plant.Plant`.
        q0, v0: initial state.
        duration: simulated time [s]; dt: step [s].
        tau: None (zero), a ``(nv,)`` array, or a function ``t -> (nv,)`` [N, N·m].
        integrator: ``"rk4"`` or ``"semi_implicit"``.
        callback: called as ``callback(t, q, v)`` after every step.
    """
    from ._validation import as_vector, check_finite, check_positive

    dt = check_positive("dt", dt)
    t0 = check_finite("t0", t0)
    n = int(round(check_positive("duration", duration) / dt))
    if n < 1:
        raise InvalidParameterError("duration", duration, f"at least one step dt={dt:g} s")
    step = get_integrator(integrator)
    model = plant.model
    zero = np.zeros(model.nv)
    tau_fn: Callable[[float], ArrayLike]
    if tau is None:
        tau_fn = lambda _t: zero  # noqa: E731
    elif callable(tau):
        tau_fn = tau
    else:
        const = tau
        tau_fn = lambda _t: const  # noqa: E731
    ts = t0 + dt * np.arange(n + 1)
    qs = np.empty((n + 1, model.nq))
    vs = np.empty((n + 1, model.nv))
    q, v = as_vector("q0", q0, model.nq).copy(), as_vector("v0", v0, model.nv).copy()
    qs[0], vs[0] = q, v
    for i in range(n):
        tau_i = as_vector("tau", tau_fn(ts[i]), model.nv)
        try:
            q, v, _ = step(model, plant.dynamics, q, v, tau_i, ts[i], dt)
        except (np.linalg.LinAlgError, FloatingPointError, ZeroDivisionError) as err:
            raise SimulationDiverged(
                float(ts[i]),
                i,
                f"numerical failure in the plant step: {err}",
                (ts[: i + 1], qs[: i + 1], vs[: i + 1]),
            ) from err
        if not (np.isfinite(q).all() and np.isfinite(v).all()):
            raise SimulationDiverged(
                float(ts[i + 1]), i + 1, "non-finite state", (ts[: i + 1], qs[: i + 1], vs[: i + 1])
            )
        qs[i + 1], vs[i + 1] = q, v
        if callback is not None:
            callback(ts[i + 1], q, v)
    return ts, qs, vs
