r"""Lemma 1 and Theorem 1 of the paper, evaluated on models and on runs.

Lemma 1: the TDE estimation error stays bounded if
:math:`\|M^{-1}(t)\bar M(t) - I\| < 1` for all :math:`t`; :func:`lemma1_margin`
computes the spectral norm.

Theorem 1: with :math:`\mathcal K = [[0, I], [-K_P, -K_D]]`, :math:`\Theta` solving
:math:`\mathcal K^T\Theta + \Theta\mathcal K = -\Lambda` and
:math:`V = \tfrac12\tilde x^T\Theta\tilde x`,
:math:`\dot V = -\tfrac12\tilde x^T\Lambda\tilde x + \tilde x^T\xi` with
:math:`\xi = \Theta\phi`, :math:`\phi = [0; \Lambda_{est}]`.  So :math:`\dot V < 0`
whenever :math:`\|\tilde x\| > r = \sup\|\xi\| / (\tfrac12\lambda_{min}(\Lambda) - \rho)`.
(The paper's eq. (33) drops the ½ in front of :math:`\lambda_{min}(\Lambda)`; we
keep it.)  The error then enters, and stays in, the smallest level set of
:math:`V` containing that ball, radius :math:`b = r\sqrt{\lambda_{max}(\Theta)/\lambda_{min}(\Theta)}`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike
from scipy.linalg import lapack

from .._validation import as_gain
from ..exceptions import InvalidParameterError

if TYPE_CHECKING:
    from ..result import SimulationResult


def lemma1_margin(M: np.ndarray, Mbar: np.ndarray) -> float:
    r""":math:`\|M^{-1}\bar M - I\|_2` (spectral norm); Lemma 1 holds when it is < 1."""
    return lemma1_margin_from_inverse(np.linalg.inv(M), Mbar)


def lemma1_margin_from_inverse(Minv: np.ndarray, Mbar: np.ndarray) -> float:
    r"""Same as :func:`lemma1_margin` given :math:`M^{-1}` (e.g. :func:`pinocchio.cholesky.computeMinv`)."""
    X = Minv @ Mbar
    X.flat[:: X.shape[0] + 1] -= 1.0
    if not np.isfinite(X).all():
        return float("nan")
    # LAPACK's divide-and-conquer SVD directly: a third of np.linalg.svd's overhead on 8x8
    return float(lapack.dgesdd(X, compute_uv=0)[1][0])


def lemma1_margins_from_inverses(Minv: np.ndarray, Mbar: np.ndarray) -> np.ndarray:
    """Batched :func:`lemma1_margin_from_inverse` over stacks ``(N, n, n)``; returns ``(N,)``.

    A step whose matrices are not finite (a diverging run) gets NaN, never an
    exception: the margin log must not lose the run it describes.
    """
    X = np.matmul(Minv, Mbar)
    n = X.shape[-1]
    X[:, np.arange(n), np.arange(n)] -= 1.0
    out = np.full(X.shape[0], np.nan)
    ok = np.isfinite(X).all(axis=(1, 2))
    if ok.any():
        try:
            out[ok] = np.linalg.svd(X[ok], compute_uv=False)[:, 0]
        except np.linalg.LinAlgError:  # finite but too large to converge: one at a time
            idx = np.flatnonzero(ok)
            for i in idx:
                try:
                    out[i] = np.linalg.svd(X[i], compute_uv=False)[0]
                except np.linalg.LinAlgError:
                    out[i] = np.inf
    return out


def closed_loop_matrix(kp: ArrayLike, kd: ArrayLike, n: int) -> np.ndarray:
    r""":math:`\mathcal K = [[0, I], [-K_P, -K_D]]`, shape ``(2n, 2n)``."""
    KP, KD = np.diag(as_gain("kp", kp, n)), np.diag(as_gain("kd", kd, n))
    return np.block([[np.zeros((n, n)), np.eye(n)], [-KP, -KD]])


@dataclass(frozen=True)
class Theorem1Report:
    """Ultimate-boundedness check of a TDE run (paper Theorem 1).

    Attributes:
        Theta: Lyapunov matrix Θ, shape ``(2n, 2n)``.
        V: Lyapunov function along the run, shape ``(N,)``.
        xi_sup: measured :math:`\\sup_t\\|\\xi(t)\\|` over the window used.
        radius: ball radius ``r`` outside which :math:`\\dot V < 0`.
        bound: ultimate bound ``b`` (level set of V containing the ball).
        error_norm: :math:`\\|\\tilde x(t)\\|`, shape ``(N,)``.
        entered: whether the error ends inside the bound and stays.
        entry_time: first time after which :math:`\\|\\tilde x\\| \\le b` for good [s], or None.
    """

    Theta: np.ndarray
    V: np.ndarray
    xi_sup: float
    radius: float
    bound: float
    error_norm: np.ndarray
    entered: bool
    entry_time: float | None


def theorem1_report(
    result: SimulationResult,
    kp: ArrayLike,
    kd: ArrayLike,
    Lambda: np.ndarray | None = None,
    rho_fraction: float = 0.5,
    skip: float = 0.0,
) -> Theorem1Report:
    """Evaluate Theorem 1 on a :class:`~biofish_pin.simulation.SimulationResult`.

    The estimation error is measured as :math:`\\Lambda_{est} = \\ddot{\\tilde q} - u`
    from the plant's acceleration over each control step.

    Args:
        result: a TDE run.
        kp, kd: the TDE gains.
        Lambda: positive-definite :math:`\\Lambda` (identity when omitted).
        rho_fraction: :math:`\\rho` as a fraction of :math:`\\tfrac12\\lambda_{min}(\\Lambda)`, in (0, 1).
        skip: ignore the first ``skip`` seconds when taking :math:`\\sup\\|\\xi\\|` [s]
            (the start-up transient of the delay buffer).
    """
    if not 0.0 < rho_fraction < 1.0:
        raise InvalidParameterError("rho_fraction", rho_fraction, "a number in (0, 1)")
    n = result.error.shape[1]
    K = closed_loop_matrix(kp, kd, n)
    Lam = np.eye(2 * n) if Lambda is None else np.asarray(Lambda, float)
    if Lam.shape != (2 * n, 2 * n) or np.linalg.eigvalsh(0.5 * (Lam + Lam.T)).min() <= 0:
        raise InvalidParameterError(
            "Lambda", Lam.shape, f"a positive definite {2 * n}x{2 * n} matrix"
        )
    Theta = scipy.linalg.solve_continuous_lyapunov(K.T, -Lam)
    e, de = result.error, result.error_rate
    x = np.hstack([e, de])
    u = -as_gain("kd", kd, n) * de - as_gain("kp", kp, n) * e
    lam_est = (result.a - result.a_ref) - u
    phi = np.hstack([np.zeros_like(lam_est), lam_est])
    xi = phi @ Theta.T
    mask = result.t >= skip
    xi_sup = float(np.linalg.norm(xi[mask], axis=1).max())
    half_min = 0.5 * np.linalg.eigvalsh(Lam).min()
    r = xi_sup / (half_min * (1.0 - rho_fraction))
    eig = np.linalg.eigvalsh(Theta)
    b = r * np.sqrt(eig.max() / eig.min())
    norm = np.linalg.norm(x, axis=1)
    V = 0.5 * np.einsum("ti,ij,tj->t", x, Theta, x)
    outside = np.nonzero(norm > b)[0]
    if outside.size == 0:
        entered, entry = True, float(result.t[0])
    elif outside[-1] == len(norm) - 1:
        entered, entry = False, None
    else:
        entered, entry = True, float(result.t[outside[-1] + 1])
    return Theorem1Report(Theta, V, xi_sup, r, b, norm, entered, entry)
