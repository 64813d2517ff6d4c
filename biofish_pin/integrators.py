r"""Fixed-step integrators on the configuration manifold.

Both take the plant's forward dynamics ``f(q, v, tau, t) -> a`` and advance
``(q, v)`` by ``dt`` [s] under a constant (zero-order-hold) ``tau``.
Configurations are moved with :func:`pinocchio.integrate`, so the free-flyer's
quaternion stays on SE(3).

``semi_implicit``
    symplectic (semi-implicit) Euler: :math:`v^+ = v + a\,dt`,
    :math:`q^+ = q \oplus v^+ dt`; one dynamics evaluation per step.
``rk4``
    classical Runge–Kutta 4 on the manifold (the stages are taken in the
    tangent space at ``q``); four evaluations per step.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

from .exceptions import InvalidParameterError

Dynamics = Callable[[np.ndarray, np.ndarray, np.ndarray, float], np.ndarray]

INTEGRATORS = ("semi_implicit", "rk4")


def semi_implicit_step(model: pin.Model, f: Dynamics, q, v, tau, t: float, dt: float):
    """One symplectic-Euler step; returns ``(q_next, v_next, a)``."""
    a = f(q, v, tau, t)
    v_next = v + dt * a
    return pin.integrate(model, q, dt * v_next), v_next, a


def rk4_step(model: pin.Model, f: Dynamics, q, v, tau, t: float, dt: float):
    """One RK4 step on the manifold; returns ``(q_next, v_next, a)`` with ``a`` the RK4 mean."""
    h = 0.5 * dt
    a1 = f(q, v, tau, t)
    v2 = v + h * a1
    q2 = pin.integrate(model, q, h * v)
    a2 = f(q2, v2, tau, t + h)
    v3 = v + h * a2
    q3 = pin.integrate(model, q, h * v2)
    a3 = f(q3, v3, tau, t + h)
    v4 = v + dt * a3
    q4 = pin.integrate(model, q, dt * v3)
    a4 = f(q4, v4, tau, t + dt)
    dq = (v + 2.0 * v2 + 2.0 * v3 + v4) * (dt / 6.0)
    a = (a1 + 2.0 * a2 + 2.0 * a3 + a4) / 6.0
    return pin.integrate(model, q, dq), v + dt * a, a


def get_integrator(name: str):
    """The step function called ``name`` (one of :data:`INTEGRATORS`)."""
    if name == "semi_implicit":
        return semi_implicit_step
    if name == "rk4":
        return rk4_step
    raise InvalidParameterError("integrator", name, f"one of {INTEGRATORS}")


def integrate_open_loop(
    plant,
    q0,
    v0,
    duration: float,
    dt: float,
    tau=None,
    integrator="rk4",
    t0: float = 0.0,
    callback=None,
):
    """Integrate the plant under a constant or time-varying torque; return ``(t, q, v)``.

    Args:
        plant: a :class:`~biofish_pin.plant.Plant`.
        q0, v0: initial state.
        duration: simulated time [s]; dt: step [s].
        tau: None (zero), a ``(nv,)`` array, or a function ``t -> (nv,)`` [N, N·m].
        integrator: ``"rk4"`` or ``"semi_implicit"``.
        callback: called as ``callback(t, q, v)`` after every step.
    """
    from ._validation import check_positive

    dt = check_positive("dt", dt)
    n = int(round(check_positive("duration", duration) / dt))
    step = get_integrator(integrator)
    model = plant.model
    zero = np.zeros(model.nv)
    tau_fn = (lambda _t: zero) if tau is None else (tau if callable(tau) else (lambda _t: tau))
    ts = t0 + dt * np.arange(n + 1)
    qs = np.empty((n + 1, model.nq))
    vs = np.empty((n + 1, model.nv))
    q, v = np.array(q0, dtype=float), np.array(v0, dtype=float)
    qs[0], vs[0] = q, v
    for i in range(n):
        q, v, _ = step(model, plant.forward_dynamics, q, v, tau_fn(ts[i]), ts[i], dt)
        qs[i + 1], vs[i + 1] = q, v
        if callback is not None:
            callback(ts[i + 1], q, v)
    return ts, qs, vs
