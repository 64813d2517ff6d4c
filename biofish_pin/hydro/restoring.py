r"""Buoyancy: the restoring partner of the rigid-body gravity.

Gravity :math:`W = m g` is part of Pinocchio's rigid-body :math:`g(q)`
(``model.gravity``); this plug-in adds the buoyancy :math:`B_k = \rho g V_k`
of each link at its centre of buoyancy, upward in the world frame.  With the
default parameters every link is neutral (:math:`B_k = W_k`) and the base's
centre of gravity sits 10 mm below its centre of buoyancy, so the vehicle rights
itself in roll and pitch with moment :math:`-W\,\overline{BG}\sin\phi`.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .._validation import check_positive
from ..model import link_frame_id
from .base import ForceModel
from .context import FluidContext
from .params import HydroParams


class Buoyancy(ForceModel):
    """Buoyancy of every link at its centre of buoyancy.

    Args:
        params: the vehicle's hydrodynamic parameters (volumes [m³], centres, ρ [kg/m³]).
    """

    def __init__(self, params: HydroParams) -> None:
        self.params = params
        self._volumes = np.array([p.volume for p in params.links])
        self._rho = params.density
        self._cache: tuple[int, pin.Model, pin.Data] | None = None
        self.enabled = True

    def buoyancy_forces(self, ctx: FluidContext) -> np.ndarray:
        """Per-link wrenches in the centre frames [N], shape ``(n_links, 6)``.

        The force is :math:`B_k R_k^T e_{up}`, at the centre of buoyancy (no moment there).
        """
        g_lin = ctx.model.gravity.linear
        g = float(np.sqrt(g_lin @ g_lin))
        w = np.zeros((ctx.n_links, 6))
        if g > 0.0:
            up = -g_lin / g
            coef = (self._rho * g) * self._volumes
            if up[0] == 0.0 and up[1] == 0.0:
                # vertical gravity: R_k^T e_z is the third row of each R_k
                w[:, :3] = (coef * up[2])[:, None] * ctx.R[:, 2, :]
            else:
                w[:, :3] = coef[:, None] * np.einsum("kij,i->kj", ctx.R, up)
        return w

    def _buoyancy_model(self, model: pin.Model) -> tuple[pin.Model, pin.Data]:
        """A copy of ``model`` whose "weights" are the buoyancies, with gravity pointing up.

        Each link gets a point mass :math:`\rho V_k` at its centre of buoyancy, so
        Pinocchio's generalized gravity of that model is minus the generalized
        buoyancy force, in one C++ call.
        """
        key = id(model)
        if self._cache is None or self._cache[0] != key:
            mb = model.copy()
            for i in range(1, mb.njoints):
                mb.inertias[i] = pin.Inertia.Zero()
            for k, link in enumerate(self.params.links):
                body = mb.frames[link_frame_id(mb, link.name)]
                center = body.placement.act(link.center)
                mb.inertias[body.parentJoint] += pin.Inertia(
                    self._rho * self._volumes[k], center, np.zeros((3, 3))
                )
            mb.gravity = pin.Motion(-model.gravity.linear, np.zeros(3))
            self._cache = (key, mb, mb.createData())
        return self._cache[1], self._cache[2]

    def force(self, ctx: FluidContext, t: float) -> np.ndarray:
        mb, db = self._buoyancy_model(ctx.model)
        return -pin.computeGeneralizedGravity(mb, db, ctx.q)

    def scaled(self, s: float) -> Buoyancy:
        return Buoyancy(self.params.scaled(check_positive("s", s)))

    def __repr__(self) -> str:
        return f"Buoyancy(V={self._volumes.sum():.4g} m^3, rho={self._rho:g})"
