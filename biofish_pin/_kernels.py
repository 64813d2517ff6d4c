"""Compiled (numba) kernels of the hot path, with NumPy references kept beside their callers.

On 3–8-element arrays a NumPy call costs ~1 µs of dispatch for nanoseconds of
arithmetic; these kernels fuse each force model's arithmetic (and the TDE law's)
into one call.  Every kernel has an obviously-correct NumPy twin in the module
that calls it (``AddedMass.wrenches``, ``Damping.wrenches``, ...) and the tests
compare the two.  ``cache=True`` keeps compiled code in ``__pycache__``.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def added_mass_force(J, MA, vr, acc, coriolis=True, munk=True):  # pragma: no cover - compiled
    """Σ_k J_kᵀ w_k with w_k = −[M_A,k acc_k + ν_r,k ×* (M_A,k ν_r,k)]; ``coriolis=False``
    drops the cross term, ``munk=False`` its entries PVS sets to zero
    (:class:`~biofish_pin.hydro.params.HydroParams`)."""
    n, _, nv = J.shape
    out = np.zeros(nv)
    w = np.empty(6)
    h = np.empty(6)
    for k in range(n):
        for i in range(6):
            s_h = 0.0
            s_a = 0.0
            for j in range(6):
                s_h += MA[k, i, j] * vr[k, j]
                s_a += MA[k, i, j] * acc[k, j]
            h[i] = s_h
            w[i] = s_a
        u0, u1, u2, o0, o1, o2 = vr[k, 0], vr[k, 1], vr[k, 2], vr[k, 3], vr[k, 4], vr[k, 5]
        if coriolis:
            w[0] += o1 * h[2] - o2 * h[1]
            w[1] += o2 * h[0] - o0 * h[2]
            w[2] += o0 * h[1] - o1 * h[0]
            w[3] += o1 * h[5] - o2 * h[4] + u1 * h[2] - u2 * h[1]
            w[4] += o2 * h[3] - o0 * h[5] + u2 * h[0] - u0 * h[2]
            w[5] += o0 * h[4] - o1 * h[3] + u0 * h[1] - u1 * h[0]
            if not munk:  # minus C_A[i, j] nu_j of the entries PVS zeroes (p = h[0:3])
                w[0] -= h[2] * o1 - h[1] * o2
                w[1] -= h[0] * o2
                w[2] -= -h[0] * o1
                w[4] -= -h[2] * u0 + h[0] * u2
                w[5] -= h[1] * u0 - h[0] * u1
        for c in range(nv):
            s = 0.0
            for i in range(6):
                s += J[k, i, c] * w[i]
            out[c] -= s
    return out


@njit(cache=True)
def congruence_sum(J, MA):  # pragma: no cover - compiled
    """Σ_k J_kᵀ M_A,k J_k, shape (nv, nv)."""
    n, _, nv = J.shape
    out = np.zeros((nv, nv))
    tmp = np.empty((6, nv))
    for k in range(n):
        for i in range(6):
            for c in range(nv):
                s = 0.0
                for j in range(6):
                    s += MA[k, i, j] * J[k, j, c]
                tmp[i, c] = s
        for r in range(nv):
            for c in range(r, nv):
                s = 0.0
                for i in range(6):
                    s += J[k, i, r] * tmp[i, c]
                out[r, c] += s
    for r in range(nv):
        for c in range(r):
            out[r, c] = out[c, r]
    return out


@njit(cache=True)
def damping_force(J, Dl, Dq, vr):  # pragma: no cover - compiled
    """Σ_k J_kᵀ [−(D_l + D_q |ν_r|) ν_r]_k."""
    n, _, nv = J.shape
    out = np.zeros(nv)
    for k in range(n):
        for i in range(6):
            x = vr[k, i]
            f = -(Dl[k, i] + Dq[k, i] * abs(x)) * x
            if f != 0.0:
                for c in range(nv):
                    out[c] += J[k, i, c] * f
    return out


@njit(cache=True)
def coupled_damping_force(J, Xl, Xq, Du, vr):  # pragma: no cover - compiled
    """Σ_k J_kᵀ [−(X_l ν_r + X_q (|ν_r| ∘ ν_r) + |u_r| D_u ν_r)]_k (the off-diagonal and
    forward-speed damping of :class:`~biofish_pin.hydro.damping.Damping`)."""
    n, _, nv = J.shape
    out = np.zeros(nv)
    for k in range(n):
        su = abs(vr[k, 0])
        for i in range(6):
            f = 0.0
            for j in range(6):
                x = vr[k, j]
                f -= (Xl[k, i, j] + su * Du[k, i, j]) * x + Xq[k, i, j] * abs(x) * x
            if f != 0.0:
                for c in range(nv):
                    out[c] += J[k, i, c] * f
    return out


@njit(cache=True)
def lighthill_force(J, vr, omega, wdot0, m, mL):  # pragma: no cover - compiled
    """J_linᵀ F at the trailing edge, F without its acceleration-proportional part."""
    u, w = vr[0], vr[1]
    F0 = 0.5 * m * w * w + mL * w * omega[2]
    F1 = -m * u * w - mL * wdot0
    F2 = -mL * w * omega[0]
    nv = J.shape[1]
    out = np.empty(nv)
    for c in range(nv):
        out[c] = J[0, c] * F0 + J[1, c] * F1 + J[2, c] * F2
    return out


@njit(cache=True)
def scaled_outer(row, s):  # pragma: no cover - compiled
    """s · row rowᵀ."""
    nv = row.shape[0]
    out = np.empty((nv, nv))
    for r in range(nv):
        a = s * row[r]
        for c in range(nv):
            out[r, c] = a * row[c]
    return out


@njit(cache=True)
def paper_disturbance_base(x, linear, coulomb, amplitude, frequency, t, nv):  # pragma: no cover
    """−d = k₁x + k₂ sign(x) − k₃ sin(ωt) on the first six coordinates of an ``(nv,)`` vector."""
    out = np.zeros(nv)
    s = amplitude * np.sin(frequency * t)
    for i in range(6):
        xi = x[i]
        sg = 1.0 if xi > 0.0 else (-1.0 if xi < 0.0 else 0.0)
        out[i] = linear * xi + coulomb * sg - s
    return out


@njit(cache=True)
def cpg_joint_samples(Y, psi, gain, beta, q_ref, v_ref, a_ref, iq, iv):  # pragma: no cover
    """The tail CPG's joint angles, rates and accelerations from its filter and phase states
    ``Y[b, c, i, k]`` (:func:`biofish_pin.tasks.swim.cpg.segments` is the NumPy twin), written into
    ``q_ref[b, k, iq + j]``, ``v_ref[b, k, iv + j]``, ``a_ref[b, k, iv + j]``."""
    B, _, _, n = Y.shape
    two_pi = 2.0 * np.pi
    for b in range(B):
        for k in range(n):
            f, df = Y[b, 0, 0, k], Y[b, 0, 1, k]
            A, dA, ddA = Y[b, 1, 0, k], Y[b, 1, 1, k], Y[b, 1, 2, k]
            bb, db, ddb = Y[b, 2, 0, k], Y[b, 2, 1, k], Y[b, 2, 2, k]
            w = two_pi * f
            for j in range(psi.shape[0]):
                arg = Y[b, 0, 3, k] + psi[j]
                sn, cs = np.sin(arg), np.cos(arg)
                Ag, dAg = A * gain[j], dA * gain[j]
                q_ref[b, k, iq + j] = beta[j] * bb + Ag * sn
                v_ref[b, k, iv + j] = beta[j] * db + dAg * sn + Ag * (w * cs)
                a_ref[b, k, iv + j] = (
                    beta[j] * ddb
                    + (ddA * gain[j] - Ag * (w * w)) * sn
                    + (2.0 * dAg * w + Ag * (two_pi * df)) * cs
                )
