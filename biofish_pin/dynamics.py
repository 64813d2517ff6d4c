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


def _has_composite_joint(model: pin.Model) -> bool:
    return any(j.shortname() == "JointModelComposite" for j in model.joints)


def coriolis_matrix(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    r"""Coriolis/centrifugal matrix :math:`C(q, v)`, shape ``(nv, nv)``.

    Satisfies :math:`C v = \mathrm{nle}(q, v) - g(q)` and :math:`\dot M = C + C^T`.

    Uses :func:`pinocchio.computeCoriolisMatrix`.  For models with a composite
    joint (the ``"euler"`` root), pin 4.1's ``computeCoriolisMatrix`` and
    ``computeRNEADerivatives`` return wrong values (checked in
    ``tests/test_model.py``), so there the Christoffel-form matrix is obtained
    from RNEA by polarization: with :math:`h(v) = \mathrm{nle}(q, v) - g(q)`
    quadratic in :math:`v`, column :math:`j` is
    :math:`[h(v + s e_j) - h(v - s e_j)] / (4s)`, exact up to rounding for any
    :math:`s`.
    """
    if not _has_composite_joint(model):
        return pin.computeCoriolisMatrix(model, data, q, v).copy()
    g = pin.computeGeneralizedGravity(model, data, q).copy()
    s = max(1.0, float(np.max(np.abs(v))))
    C = np.empty((model.nv, model.nv))
    e = np.zeros(model.nv)
    for j in range(model.nv):
        e[j] = s
        hp = pin.nonLinearEffects(model, data, q, v + e) - g
        hm = pin.nonLinearEffects(model, data, q, v - e) - g
        C[:, j] = (hp - hm) / (4.0 * s)
        e[j] = 0.0
    return C


def gravity(model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """Generalized gravity :math:`g(q)` [N, N·m], shape ``(nv,)``."""
    return pin.computeGeneralizedGravity(model, data, q).copy()


def nle(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Nonlinear effects :math:`C(q, v) v + g(q)` [N, N·m], shape ``(nv,)`` (RNEA with a = 0)."""
    return pin.nonLinearEffects(model, data, q, v).copy()


def kinetic_energy(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray) -> float:
    """Rigid-body kinetic energy :math:`\\tfrac12 v^T M(q) v` [J]."""
    return float(pin.computeKineticEnergy(model, data, q, v))
