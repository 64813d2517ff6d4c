r"""Added mass of each link, in the mass matrix (Fossen's form, spatial algebra).

Each link :math:`k` has a constant symmetric PSD 6×6 added-mass matrix
:math:`M_{A,k}` in its centre frame.  The water's wrench on it is

.. math::  f_k = -\left[ M_{A,k}\,(\dot\nu_k - \dot\nu_{c,k})
           + \nu_{r,k} \times^{*} (M_{A,k}\,\nu_{r,k}) \right],

with :math:`\dot\nu_k = J_k a + \dot J_k v` and :math:`\nu_r` the twist relative
to the water.  The spatial cross product :math:`\nu\times^{*}(M\nu)` is exactly
Fossen's :math:`C_A(\nu)\nu` of ``m2c`` and does no work
(:math:`\nu^T(\nu\times^{*}M\nu) = 0`).  The acceleration term goes into the
mass matrix, :math:`M_f = \sum_k J_k^T M_{A,k} J_k`, never as a lagged force
(feeding it back lagged is known to go unstable: gz-sim #1462, UUV Simulator #181).
"""

from __future__ import annotations

import numpy as np

from .. import _kernels
from .base import ForceModel
from .context import FluidContext, _cross
from .params import HydroParams


def spatial_cross_force(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    r"""Dual cross product :math:`v \times^{*} f` of a twist and a wrench (6-vectors)."""
    w, u = v[3:], v[:3]
    out = np.empty(6)
    out[:3] = _cross(w, f[:3])
    out[3:] = _cross(w, f[3:]) + _cross(u, f[:3])
    return out


class AddedMass(ForceModel):
    """Per-link 6×6 added mass with its Coriolis/centripetal term.

    Args:
        params: the vehicle's hydrodynamic parameters (``links[k].added_mass``).
    """

    def __init__(self, params: HydroParams) -> None:
        self.params = params
        self._MA = np.array([p.added_mass for p in params.links])
        self.coriolis, self.munk = params.added_mass_coriolis, params.munk_moment
        n = len(params.links)
        self._block = np.zeros((6 * n, 6 * n))
        for k in range(n):
            self._block[6 * k : 6 * k + 6, 6 * k : 6 * k + 6] = self._MA[k]
        self.enabled = True

    def wrenches(self, ctx: FluidContext) -> np.ndarray:
        """Per-link wrenches at zero generalized acceleration [N, N·m], ``(n_links, 6)``."""
        n = ctx.n_links
        vr = ctx.vr
        h = self._block @ vr.reshape(-1)  # momentum M_A ν_r, stacked
        acc = ctx.bias if ctx.still else ctx.bias - ctx.dnu_c
        w = self._block @ acc.reshape(-1)
        # ν ×* h = [ω × h_lin; ω × h_ang + u × h_lin]: on 3-vectors plain floats beat NumPy calls
        c = [0.0] * (6 * n)
        V, H = vr.reshape(-1).tolist(), h.tolist()
        for k in range(0, 6 * n, 6):
            u0, u1, u2, w0, w1, w2 = V[k : k + 6]
            f0, f1, f2, m0, m1, m2 = H[k : k + 6]
            c[k] = w1 * f2 - w2 * f1
            c[k + 1] = w2 * f0 - w0 * f2
            c[k + 2] = w0 * f1 - w1 * f0
            c[k + 3] = w1 * m2 - w2 * m1 + u1 * f2 - u2 * f1
            c[k + 4] = w2 * m0 - w0 * m2 + u2 * f0 - u0 * f2
            c[k + 5] = w0 * m1 - w1 * m0 + u0 * f1 - u1 * f0
            if not self.munk:  # the entries of C_A PVS sets to zero (HydroParams.munk_moment)
                c[k] -= f2 * w1 - f1 * w2
                c[k + 1] -= f0 * w2
                c[k + 2] += f0 * w1
                c[k + 4] -= -f2 * u0 + f0 * u2
                c[k + 5] -= f1 * u0 - f0 * u1
        if self.coriolis:
            w += c
        return -w.reshape(n, 6)

    def force(self, ctx: FluidContext, t: float) -> np.ndarray:
        """Σ J_kᵀ w_k of :meth:`wrenches`, fused in one compiled kernel."""
        acc = ctx.bias if ctx.still else ctx.bias - ctx.dnu_c
        return _kernels.added_mass_force(ctx.J, self._MA, ctx.vr, acc, self.coriolis, self.munk)

    def mass(self, ctx: FluidContext) -> np.ndarray:
        """Σ J_kᵀ M_A,k J_k (the NumPy twin is ``J_flat.T @ block @ J_flat``)."""
        return _kernels.congruence_sum(ctx.J, self._MA)

    def kinetic_energy(self, ctx: FluidContext) -> float:
        r"""Fluid kinetic energy :math:`\tfrac12\sum_k \nu_{r,k}^T M_{A,k}\nu_{r,k}` [J]."""
        return 0.5 * float(sum(ctx.vr[k] @ self._MA[k] @ ctx.vr[k] for k in range(ctx.n_links)))

    def scaled(self, s: float) -> AddedMass:
        return AddedMass(self.params.scaled(s))

    def __repr__(self) -> str:
        return f"AddedMass(diag of the first link={np.diag(self._MA[0]).round(4).tolist()})"
