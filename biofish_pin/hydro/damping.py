r"""Linear + quadratic damping of each link on its velocity relative to the water.

.. math::  f_k = -\left(D_{l,k} + D_{q,k}\,|\nu_{r,k}|\right)\nu_{r,k}

with diagonal :math:`D_l` [N·s/m, N·m·s] and :math:`D_q` [kg/m, kg·m²] in the
link's centre frame (Fossen's :math:`D(\nu_r)\nu_r`), plus, where a vehicle declares them,
off-diagonal terms, a forward-speed linear damping and a linear damping that fades with the
speed, :math:`D_{l,i}e^{-c_i U_r}` (:class:`~biofish_pin.hydro.params.LinkHydroParams`):

.. math::  f_k \mathrel{-}= X_{l,k}\,\nu_{r,k} + X_{q,k}\,(|\nu_{r,k}| \circ \nu_{r,k})
           + |u_{r,k}|\,D_{u,k}\,\nu_{r,k}

The power the diagonal terms take out, :math:`\nu_r^T f \le 0`, is what makes a coasting
vehicle slow down (the couplings dissipate when their symmetric parts are positive
semidefinite).
"""

from __future__ import annotations

import numpy as np

from .. import _kernels
from .base import ForceModel
from .context import FluidContext
from .params import HydroParams


class Damping(ForceModel):
    """Viscous and pressure drag of every link.

    Args:
        params: the vehicle's hydrodynamic parameters.
        linear: include the linear part.
        quadratic: include the quadratic part.
    """

    def __init__(self, params: HydroParams, *, linear: bool = True, quadratic: bool = True):
        self.params = params
        self.linear, self.quadratic = linear, quadratic
        self._Dl = np.array([p.linear_damping for p in params.links]) * float(linear)
        self._Dq = np.array([p.quadratic_damping for p in params.links]) * float(quadratic)
        self.coupled = any(p.coupled for p in params.links)
        self._Xl = np.array([p.linear_coupling for p in params.links]) * float(linear)
        self._Du = np.array([p.speed_damping for p in params.links]) * float(linear)
        self._Xq = np.array([p.quadratic_coupling for p in params.links]) * float(quadratic)
        self._decay = np.array([p.linear_damping_decay for p in params.links])
        self.decays = bool(linear and self._decay.any())
        self.enabled = True

    def linear_at(self, vr: np.ndarray) -> np.ndarray:
        """The diagonal linear damping ``(n_links, 6)`` at the relative twists ``vr``:
        :math:`D_{l,i} e^{-c_i U_r}` (no decay: :math:`D_l` itself)."""
        if not self.decays:
            return self._Dl
        speed = np.sqrt(np.einsum("ki,ki->k", vr[:, :3], vr[:, :3]))[:, None]
        return self._Dl * np.exp(-self._decay * speed)

    def wrenches(self, ctx: FluidContext) -> np.ndarray:
        """Per-link damping wrenches in the centre frames [N, N·m], ``(n_links, 6)``."""
        vr = ctx.vr
        w = -(self.linear_at(vr) + self._Dq * np.abs(vr)) * vr
        if self.coupled:
            speed = np.abs(vr[:, :1, None])  # |u_r| per link
            w -= np.einsum("kij,kj->ki", self._Xl + speed * self._Du, vr)
            w -= np.einsum("kij,kj->ki", self._Xq, np.abs(vr) * vr)
        return w

    def force(self, ctx: FluidContext, t: float) -> np.ndarray:
        """Σ J_kᵀ of :meth:`wrenches`, fused in one compiled kernel."""
        out = _kernels.damping_force(ctx.J, self.linear_at(ctx.vr), self._Dq, ctx.vr)
        if self.coupled:
            out += _kernels.coupled_damping_force(ctx.J, self._Xl, self._Xq, self._Du, ctx.vr)
        return out

    def scaled(self, s: float) -> Damping:
        return Damping(self.params.scaled(s), linear=self.linear, quadratic=self.quadratic)

    def __repr__(self) -> str:
        return f"Damping(linear={self.linear}, quadratic={self.quadratic})"
