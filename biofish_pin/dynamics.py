r"""Rigid-body terms of :math:`M(q)\ddot q + C(q, \dot q)\dot q + g(q) = \tau`.

Thin, documented wrappers over Pinocchio's algorithms (no re-implementation):

* :func:`mass_matrix` — CRBA, the full symmetric :math:`M(q)` [kg, kg·m, kg·m²];
* :func:`coriolis_matrix` — :func:`pinocchio.computeCoriolisMatrix`, the
  :math:`C(q, v)` with :math:`\dot M - 2C` skew-symmetric;
* :func:`gravity` — :func:`pinocchio.computeGeneralizedGravity`, :math:`g(q)` [N, N·m];
* :func:`nle` — :func:`pinocchio.nonLinearEffects`, :math:`C(q, v)v + g(q)`.

Each takes ``(model, data, q[, v])`` like Pinocchio and returns a copy.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def mass_matrix(model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """Joint-space inertia matrix :math:`M(q)`, shape ``(nv, nv)``, symmetric (CRBA)."""
    M = pin.crba(model, data, q)
    # pin >= 3 fills the whole matrix; older releases only the upper triangle.
    return np.triu(M) + np.triu(M, 1).T


def coriolis_matrix(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    r"""Coriolis/centrifugal matrix :math:`C(q, v)`, shape ``(nv, nv)``.

    Satisfies :math:`C v = \mathrm{nle}(q, v) - g(q)` and :math:`\dot M = C + C^T`.
    """
    return pin.computeCoriolisMatrix(model, data, q, v).copy()


def gravity(model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """Generalized gravity :math:`g(q)` [N, N·m], shape ``(nv,)``."""
    return pin.computeGeneralizedGravity(model, data, q).copy()


def nle(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Nonlinear effects :math:`C(q, v) v + g(q)` [N, N·m], shape ``(nv,)`` (RNEA with a = 0)."""
    return pin.nonLinearEffects(model, data, q, v).copy()


def kinetic_energy(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray) -> float:
    """Rigid-body kinetic energy :math:`\\tfrac12 v^T M(q) v` [J]."""
    return float(pin.computeKineticEnergy(model, data, q, v))
