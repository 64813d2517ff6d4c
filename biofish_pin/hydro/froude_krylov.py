r"""Froude–Krylov force: the pressure gradient of water that accelerates.

Water accelerating at :math:`\dot u_c` (world frame, spatially uniform) has a
pressure gradient :math:`\nabla p = -\rho\,\dot u_c` (Euler's equation, gravity
left to the hydrostatic :class:`~biofish_pin.hydro.restoring.Buoyancy`).  On a
link of displaced volume :math:`V_k` it integrates to

.. math::  f_k = \rho V_k\, R_k^T \dot u_c ,

acting at the centre of buoyancy (the centroid of the displaced volume), so
there is no moment about that point; the moment about any other point follows
from the centre-frame Jacobian.  Together with the added-mass term
:math:`-M_A(\dot\nu - \dot\nu_c)` it makes a neutrally buoyant body in a
uniformly accelerating current accelerate with the water (Fossen 2021, §10.4:
with :math:`m = \rho V` the relative acceleration is zero).  Without it such a
body lags the water by its rigid-body mass.

Reference: T. I. Fossen, *Handbook of Marine Craft Hydrodynamics and Motion
Control*, 2nd ed., Wiley 2021, §6.5 and §10.4 (current as relative velocity);
J. N. Newman, *Marine Hydrodynamics*, MIT Press 1977, §4.13 (Froude–Krylov).
"""

from __future__ import annotations

import numpy as np

from .._validation import check_positive
from .base import ForceModel
from .context import FluidContext
from .params import HydroParams


class FroudeKrylov(ForceModel):
    """Pressure-gradient force of an accelerating current on every link.

    Args:
        params: the vehicle's hydrodynamic parameters (volumes [m³], ρ [kg/m³]).
    """

    def __init__(self, params: HydroParams) -> None:
        self.params = params
        self._displaced = params.density * np.array([p.volume for p in params.links])  # [kg]
        self.enabled = True

    def wrenches(self, ctx: FluidContext, t: float) -> np.ndarray:
        """Per-link wrenches in the centre frames [N, N·m], ``(n_links, 6)``."""
        w = np.zeros((ctx.n_links, 6))
        if ctx.still:
            return w
        du = ctx.current.acceleration(t)
        if not du.any():
            return w
        # R_k^T du for every link at once: (n, 3, 3)^T · (3,)
        w[:, :3] = self._displaced[:, None] * np.einsum("kij,i->kj", ctx.R, du)
        return w

    def force(self, ctx: FluidContext, t: float) -> np.ndarray:
        if ctx.still:
            return np.zeros(ctx.model.nv)
        return ctx.generalized(self.wrenches(ctx, t))

    def scaled(self, s: float) -> FroudeKrylov:
        return FroudeKrylov(self.params.scaled(check_positive("s", s)))

    def __repr__(self) -> str:
        return f"FroudeKrylov(displaced mass={self._displaced.sum():.4g} kg)"
