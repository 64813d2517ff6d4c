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
from ..metrics import residual_window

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
        window_start: start of the final window [s] (:func:`~biofish_pin.metrics.residual_window`).
        xi_sup_final: :math:`\\sup\\|\\xi\\|` over the final window: the estimation error the
            loop actually lives with once the start-up is over.
        bound_final: the ultimate bound ``b`` computed from ``xi_sup_final`` (the same
            formula): what Theorem 1 predicts from the measured steady estimation error.
        final_error: :math:`\\max\\|\\tilde x\\|` over the final window (realised).
        measured_bound: :math:`\\|e^{\\mathcal K t}\\|\\,\\|\\tilde x(0)\\| + \\int_0^t
            \\|e^{\\mathcal K (t-s)}\\|\\,\\|\\phi(s)\\|\\,ds` at each sample, shape ``(N,)``: the bound
            of the error dynamics :math:`\\dot{\\tilde x} = \\mathcal K\\tilde x + \\phi` driven by the
            estimation error measured along the run (rigorous for a full log,
            ``log_every = 1``; the integral is sampled at the logged steps).
        bound_measured: ``measured_bound``'s maximum over the final window.
    """

    Theta: np.ndarray
    V: np.ndarray
    xi_sup: float
    radius: float
    bound: float
    error_norm: np.ndarray
    entered: bool
    entry_time: float | None
    window_start: float = float("nan")
    xi_sup_final: float = float("nan")
    bound_final: float = float("nan")
    final_error: float = float("nan")
    measured_bound: np.ndarray | None = None
    bound_measured: float = float("nan")

    def __str__(self) -> str:
        """A summary: the bound, when the error entered it, the measured bound and the final
        error (the arrays stay attributes: ``report.V``, ``report.error_norm``, ...)."""
        entry = "never" if self.entry_time is None else f"at t = {self.entry_time:.3g} s"
        return (
            f"Theorem 1: ultimate bound b = {self.bound:.4g} (ball radius {self.radius:.4g}, "
            f"sup|xi| = {self.xi_sup:.4g}); the error entered it {entry}"
            f"{' and stayed' if self.entered else ', not for good'}; over the final window "
            f"(from {self.window_start:.3g} s): measured bound {self.bound_measured:.4g}, "
            f"final error {self.final_error:.4g} ({self.conservatism:.3g}x below the measured "
            f"bound), b from the final sup|xi| {self.bound_final:.4g}"
        )

    def __repr__(self) -> str:
        n = self.error_norm.size
        return (
            f"Theorem1Report(bound={self.bound:.4g}, entered={self.entered}, "
            f"entry_time={self.entry_time}, bound_measured={self.bound_measured:.4g}, "
            f"final_error={self.final_error:.4g}, {n} samples)"
        )

    @property
    def conservatism(self) -> float:
        """``bound_measured / final_error``: how far the bound from the measured estimation
        error sits above the error realised over the same window (≥ 1 when it holds)."""
        return self.bound_measured / self.final_error if self.final_error > 0 else float("inf")


def theorem1_report(
    result: SimulationResult,
    kp: ArrayLike,
    kd: ArrayLike,
    Lambda: np.ndarray | None = None,
    rho_fraction: float = 0.5,
    skip: float = 0.0,
    window: float | None = None,
) -> Theorem1Report:
    """Evaluate Theorem 1 on a :class:`~biofish_pin.sim.simulator.SimulationResult`.

    The estimation error is measured as :math:`\\Lambda_{est} = \\ddot{\\tilde q} - u`
    from the plant's acceleration over each control step.

    Args:
        result: a TDE run.
        kp, kd: the TDE gains.
        Lambda: positive-definite :math:`\\Lambda` (identity when omitted).
        rho_fraction: :math:`\\rho` as a fraction of :math:`\\tfrac12\\lambda_{min}(\\Lambda)`, in (0, 1).
        skip: ignore the first ``skip`` seconds when taking :math:`\\sup\\|\\xi\\|` [s]
            (the start-up transient of the delay buffer).
        window: the final window [s] of ``xi_sup_final``, ``bound_final`` and
            ``final_error`` (default :func:`~biofish_pin.metrics.residual_window` of the run).

    The worst-case ``bound`` (Theorem 1 as stated) takes the largest estimation error of the
    run: a Lyapunov level set, conservative by the condition number of Θ and by
    :math:`1/((1-\\rho)\\tfrac12\\lambda_{min}(\\Lambda))`, and set by the one-step spikes
    of the estimation error (a delayed ``sign(x)`` term: large but 1 ms long).
    ``bound_final`` is the same formula on the final window's largest estimation error.
    ``measured_bound`` integrates the measured estimation error through the error
    dynamics, so a short spike counts by its area, not its height.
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
    xi_norm = np.linalg.norm(xi, axis=1)
    xi_sup = float(xi_norm[mask].max())
    half_min = 0.5 * np.linalg.eigvalsh(Lam).min()
    eig = np.linalg.eigvalsh(Theta)
    gain = np.sqrt(eig.max() / eig.min()) / (half_min * (1.0 - rho_fraction))
    r = xi_sup / (half_min * (1.0 - rho_fraction))
    b = xi_sup * gain
    norm = np.linalg.norm(x, axis=1)
    t = result.t
    if window is None:
        window = residual_window(float(t[-1] - t[0]))
    final = t >= t[-1] - window
    xi_final = float(xi_norm[final].max())
    measured = _response_bound(
        as_gain("kp", kp, n), as_gain("kd", kd, n), t, norm[0], np.linalg.norm(phi, axis=1)
    )
    V = 0.5 * np.einsum("ti,ij,tj->t", x, Theta, x)
    outside = np.nonzero(norm > b)[0]
    if outside.size == 0:
        entered, entry = True, float(result.t[0])
    elif outside[-1] == len(norm) - 1:
        entered, entry = False, None
    else:
        entered, entry = True, float(result.t[outside[-1] + 1])
    return Theorem1Report(
        Theta,
        V,
        xi_sup,
        r,
        b,
        norm,
        entered,
        entry,
        window_start=float(t[-1] - window),
        xi_sup_final=xi_final,
        bound_final=xi_final * gain,
        final_error=float(norm[final].max()),
        measured_bound=measured,
        bound_measured=float(measured[final].max()),
    )


def _block_exp(p: float, d: float, s: np.ndarray) -> np.ndarray:
    """:math:`e^{Bs}` for :math:`B = [[0, 1], [-p, -d]]` at every ``s``, ``(n, 2, 2)``
    (closed form from B's eigenvalues; Sylvester's formula, or the Jordan form for a double
    eigenvalue)."""
    B = np.array([[0.0, 1.0], [-p, -d]])
    disc = complex(d * d - 4.0 * p)
    if abs(disc) < 1e-12 * max(1.0, d * d):
        lam = -0.5 * d
        e = np.exp(lam * s)[:, None, None]
        return e * (np.eye(2) + (B - lam * np.eye(2)) * s[:, None, None])
    root = np.sqrt(disc)
    l1, l2 = 0.5 * (-d + root), 0.5 * (-d - root)
    e1, e2 = np.exp(l1 * s), np.exp(l2 * s)
    a0 = ((l1 * e2 - l2 * e1) / (l1 - l2)).real
    a1 = ((e1 - e2) / (l1 - l2)).real
    return a0[:, None, None] * np.eye(2) + a1[:, None, None] * B


def _response_bound(
    kp: np.ndarray, kd: np.ndarray, t: np.ndarray, x0: float, phi: np.ndarray
) -> np.ndarray:
    r""":math:`h(t)\,x_0 + (h * \phi)(t)` with :math:`h(s) = \|e^{\mathcal K s}\|_2` at the
    samples ``t`` (uniform) and ``phi`` the norms of the input: the response bound of
    :math:`\dot x = \mathcal K x + \phi`.  With diagonal gains :math:`\mathcal K` is n
    independent 2×2 blocks, so :math:`h` is the largest of their norms (closed form)."""
    n = len(t)
    s = np.asarray(t, dtype=float) - float(t[0])
    h = np.zeros(n)
    for p_, d_ in {(float(a), float(b)) for a, b in zip(kp, kd, strict=True)}:
        E = _block_exp(p_, d_, s)
        fro2 = np.einsum("kij,kij->k", E, E)
        det = E[:, 0, 0] * E[:, 1, 1] - E[:, 0, 1] * E[:, 1, 0]
        sigma = np.sqrt(0.5 * (fro2 + np.sqrt(np.maximum(fro2**2 - 4.0 * det**2, 0.0))))
        h = np.maximum(h, sigma)
    if n < 2:
        return h * x0
    dt = float(t[1] - t[0])
    size = 1 << int(np.ceil(np.log2(2 * n)))
    conv = np.fft.irfft(np.fft.rfft(phi, size) * np.fft.rfft(h, size), size)[:n]
    return h * x0 + dt * np.maximum(conv, 0.0)
