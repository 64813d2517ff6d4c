r"""Linear + quadratic damping of each link on its velocity relative to the water.

.. math::  f_k = -\left(D_{l,k} + D_{q,k}\,|\nu_{r,k}|\right)\nu_{r,k}

with diagonal :math:`D_l` [N·s/m, N·m·s] and :math:`D_q` [kg/m, kg·m²] in the
link's centre frame (Fossen's :math:`D(\nu_r)\nu_r`).  The power it takes out,
:math:`\nu_r^T f \le 0`, is what makes a coasting fish slow down.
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
        self.enabled = True

    def wrenches(self, ctx: FluidContext) -> np.ndarray:
        """Per-link damping wrenches in the centre frames [N, N·m], ``(n_links, 6)``."""
        vr = ctx.vr
        return -(self._Dl + self._Dq * np.abs(vr)) * vr

    def force(self, ctx: FluidContext, t: float) -> np.ndarray:
        """Σ J_kᵀ of :meth:`wrenches`, fused in one compiled kernel."""
        return _kernels.damping_force(ctx.J, self._Dl, self._Dq, ctx.vr)

    def scaled(self, s: float) -> Damping:
        return Damping(self.params.scaled(s), linear=self.linear, quadratic=self.quadratic)

    def __repr__(self) -> str:
        return f"Damping(linear={self.linear}, quadratic={self.quadratic})"
