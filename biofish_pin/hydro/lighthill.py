r"""Lighthill's large-amplitude elongated-body reactive force at the trailing edge.

At a tail fin's trailing edge (the frame the sidecar's ``[fin] frame`` names), with
:math:`\tau_f` the unit tangent toward the nose (the frame's x axis), :math:`n_f` the lateral normal (its y axis),
:math:`v_r` the trailing edge's velocity relative to the water,
:math:`u = v_r\cdot\tau_f`, :math:`w = v_r\cdot n_f` and the virtual mass per
unit length :math:`m = \frac{\pi}{4}\rho s^2\beta` (docs/physics.md §7):

.. math::  F_{LH} = \tfrac12 m w^2 \tau_f - m u w\, n_f
           - m L_f \frac{d}{dt}(w\, n_f),
   \qquad \frac{d}{dt}(w n_f) = \dot w\, n_f + w\,\omega\times n_f

(the exact derivative: the simplified :math:`\dot w n_f` biases the mean thrust
by ≈ 60 %).  The force acts at the trailing edge; its moment about the base
follows from the trailing-edge Jacobian.  Since :math:`\dot w` contains the
generalized acceleration, the term :math:`m L_f \dot w n_f` is the fin's
virtual (added) mass: it goes into the mass matrix as
:math:`m L_f\, J_{y}^T J_{y}` (``J_y``: the lateral row of the trailing-edge
LOCAL Jacobian), and only its velocity-dependent rest enters :math:`Q_0`.

For small amplitudes the period mean tends to Lighthill's
:math:`\bar T = \frac m2\left[\langle h_t^2\rangle - U^2\langle h_x^2\rangle\right]`.
"""

from __future__ import annotations

import numpy as np

from .. import _kernels
from .base import ForceModel
from .context import FluidContext
from .params import HydroParams


class LighthillThrust(ForceModel):
    """Reactive thrust of a tail fin (Lighthill 1971).

    Args:
        params: the vehicle's hydrodynamic parameters (``fin`` and ``density``).
    """

    def __init__(self, params: HydroParams) -> None:
        self.params = params
        self.fin = params.require_fin()
        self.frames = (self.fin.frame,)
        self.m = self.fin.virtual_mass(params.density)  # [kg/m]
        self.mL = self.m * self.fin.chord  # [kg]
        self.enabled = True

    def _local_force(self, ctx: FluidContext, a: np.ndarray | None) -> np.ndarray:
        name = self.fin.frame
        vr = ctx.frame_vr[name]
        u, w = vr[0], vr[1]
        omega = ctx.frame_vel[name][3:]
        wdot = ctx.frame_bias[name][1] - ctx.frame_dnu_c[name][1]
        if a is not None:
            wdot += ctx.frame_J[name][1] @ a
        # omega x e_y = (-omega_z, 0, omega_x)
        F = np.empty(3)
        F[0] = 0.5 * self.m * w * w + self.mL * w * omega[2]
        F[1] = -self.m * u * w - self.mL * wdot
        F[2] = -self.mL * w * omega[0]
        return F

    def tip_force(self, ctx: FluidContext, a: np.ndarray | None = None) -> np.ndarray:
        """The full reactive force in the world frame [N], given the generalized acceleration ``a``.

        ``a=None`` leaves out the acceleration-proportional (virtual-mass) part.
        """
        return ctx.frame_R[self.fin.frame] @ self._local_force(ctx, a)

    def force(self, ctx: FluidContext, t: float) -> np.ndarray:
        """J_linᵀ of :meth:`_local_force` (acceleration part excluded), in one compiled kernel."""
        name = self.fin.frame
        wdot0 = ctx.frame_bias[name][1] - ctx.frame_dnu_c[name][1]
        return _kernels.lighthill_force(
            ctx.frame_J[name], ctx.frame_vr[name], ctx.frame_vel[name][3:], wdot0, self.m, self.mL
        )

    def mass(self, ctx: FluidContext) -> np.ndarray:
        """m L_f J_yᵀ J_y, the fin's virtual mass along its lateral normal."""
        return _kernels.scaled_outer(ctx.frame_J[self.fin.frame][1], self.mL)

    def scaled(self, s: float) -> LighthillThrust:
        return LighthillThrust(self.params.scaled(s))

    def __repr__(self) -> str:
        return f"LighthillThrust(m={self.m:.4g} kg/m, L_f={self.fin.chord:g} m)"
