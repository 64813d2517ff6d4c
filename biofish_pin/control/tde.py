r"""Time-delay estimation (TDE) control, paper eq. (16), in discrete time.

.. math::  \tau(p) = \bar M(p)\,u(p) - \bar M(p-L)\,\ddot{\tilde q}(p-L) + \tau(p-L),
   \qquad u = -K_D\dot{\tilde q} - K_P\tilde q,

with :math:`\gamma = L\,\Delta t` (control period :math:`\Delta t`).  The second
and third terms are the time-delayed estimate of the lumped unknown dynamics,
:math:`-\hat N(p) = \tau(p-L) - \bar M(p-L)\ddot{\tilde q}(p-L)`.

The controller never sees the plant's acceleration.  The acceleration over
control step :math:`p-1` (the one produced by the held :math:`\tau(p-1)`) is
estimated from measurements:

* ``"velocity"`` (default): backward difference :math:`(v(p) - v(p-1))/\Delta t`;
* ``"position"``: second difference
  :math:`[(q(p)\ominus q(p-1)) - (q(p-1)\ominus q(p-2))]/\Delta t^2`,

optionally with seeded Gaussian measurement noise and a first-order low-pass
filter.  :math:`\tau(p-1)` and :math:`\bar M(p-1)\ddot{\tilde q}(p-1)` are pushed
into a ring buffer of length :math:`L`, and the entry from :math:`L` steps back is
read.  Until the buffer is full, :math:`\tau = \bar M u` (no estimate yet).

:math:`\bar M` is the nominal model's mass matrix at the measured configuration
(a :class:`~biofish_pin.plant.Plant`: the 80 % model plus nominal added mass),
a constant matrix, or a callable ``q -> (nv, nv)``.

**Joint space** (``actuated=[6, 7]``: the two tail joints of a free-swimming fish): the law
runs on the actuated coordinates S only and the others get exactly zero.  A joint of a
floating body feels the *effective* inertia, the Schur complement
:math:`\bar M_{SS} - \bar M_{SH}\bar M_{HH}^{-1}\bar M_{HS}` of the unactuated block H, so
that is the :math:`\bar M` used (the joint acceleration of a free body under joint torques
is :math:`\ddot q_S = M_{eff}^{-1}(\tau_S - h_{eff})`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from .. import _kernels
from .._validation import as_gain, as_matrix, check_positive, check_spd
from ..exceptions import InvalidParameterError
from ..plant import Plant
from ..reference import ReferenceSample
from ..resources import MAX_DELAY_BUFFER_BYTES, human_bytes
from .base import Controller

ESTIMATORS = ("velocity", "position")


class TDEController(Controller):
    """The paper's TDE law (16).

    Args:
        model: the controlled model (sizes).
        kp: :math:`K_P` [1/s²], scalar or per coordinate (paper: 18).
        kd: :math:`K_D` [1/s], scalar or per coordinate (paper: 12).
        dt: control period Δt [s] (paper: γ = Δt = 1 ms).
        inertia: :math:`\\bar M`: a nominal :class:`Plant`, an ``(nv, nv)`` array,
            or a callable ``q -> (nv, nv)``.
        delay_steps: :math:`L \\ge 1`; the delay is γ = L·Δt.
        estimator: ``"velocity"`` or ``"position"``.
        noise_q, noise_v: standard deviation of the measurement noise on the
            tangent of ``q`` [m, rad] and on ``v`` [m/s, rad/s] (0: none).
        filter_time_constant: time constant of a first-order low-pass on the
            acceleration estimate [s] (None: no filter).
        seed: seed of the noise generator (a non-negative integer).
        actuated: run in joint space on these coordinate indices (see the module
            docstring); None: every coordinate.

    Raises:
        InvalidParameterError: a gain, period, delay, estimator or noise level out of
            range; an ``inertia`` that is not symmetric positive definite (a callable's
            first value is checked too); a delay whose buffer would not fit in memory.

    Attributes:
        last_inertia: :math:`\\bar M(p)` used at the last step.
        last_u: the auxiliary input :math:`u(p)` of the last step.
    """

    def __init__(
        self,
        model: pin.Model,
        *,
        kp: ArrayLike,
        kd: ArrayLike,
        dt: float,
        inertia: Plant | np.ndarray | Callable[[np.ndarray], np.ndarray],
        delay_steps: int = 1,
        estimator: str = "velocity",
        noise_q: float = 0.0,
        noise_v: float = 0.0,
        filter_time_constant: float | None = None,
        seed: int = 0,
        actuated: ArrayLike | None = None,
    ) -> None:
        super().__init__(model)
        n = self.nv
        self.actuated: np.ndarray | None = None
        if actuated is not None:
            sel = np.asarray(actuated)
            if (
                sel.ndim != 1
                or sel.size == 0
                or sel.dtype.kind not in "iu"
                or len(set(sel.tolist())) != sel.size
                or not np.all((sel >= 0) & (sel < n))
            ):
                raise InvalidParameterError(
                    "actuated", actuated, f"distinct coordinate indices in 0..{n - 1}"
                )
            self.actuated = np.sort(sel)
            self._passive = np.setdiff1d(np.arange(n), self.actuated)
        self.kp = as_gain("kp", kp, n)
        self.kd = as_gain("kd", kd, n)
        self.dt = check_positive("dt", dt)
        if (
            isinstance(delay_steps, bool)
            or not isinstance(delay_steps, (int, np.integer))
            or delay_steps < 1
        ):
            raise InvalidParameterError("delay_steps", delay_steps, "an integer L >= 1")
        buffer_bytes = 2 * 8 * int(delay_steps) * n
        if buffer_bytes > MAX_DELAY_BUFFER_BYTES:
            raise InvalidParameterError(
                "delay_steps",
                delay_steps,
                f"a delay whose ring buffer fits in {human_bytes(MAX_DELAY_BUFFER_BYTES)} "
                f"(L = {delay_steps} needs {human_bytes(buffer_bytes)}; "
                f"L <= {MAX_DELAY_BUFFER_BYTES // (16 * n)} for nv = {n})",
            )
        self.L = int(delay_steps)
        if estimator not in ESTIMATORS:
            raise InvalidParameterError("estimator", estimator, f"one of {ESTIMATORS}")
        self.estimator = estimator
        self.noise_q = check_positive("noise_q", noise_q, allow_zero=True)
        self.noise_v = check_positive("noise_v", noise_v, allow_zero=True)
        self.alpha = 1.0
        if filter_time_constant is not None:
            tc = check_positive("filter_time_constant", filter_time_constant)
            self.alpha = self.dt / (tc + self.dt)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise InvalidParameterError("seed", seed, "a non-negative integer")
        self.seed = int(seed)
        self._check_callable = False
        #: what M̄ was given as (a Plant, a matrix or a callable); the compiled backend reads it
        self.inertia_source: Plant | np.ndarray | Callable[[np.ndarray], np.ndarray] = inertia
        self._inertia: Callable[[np.ndarray], np.ndarray]
        if isinstance(inertia, Plant):
            if inertia.nv != n:
                raise InvalidParameterError("inertia", f"Plant with nv={inertia.nv}", f"nv={n}")
            self._inertia = inertia.augmented_mass_matrix
        elif callable(inertia):
            self._inertia = inertia
            self._check_callable = True  # its first value is checked like a matrix
        else:
            M = check_spd("inertia", as_matrix("inertia", inertia, (n, n)))
            self.inertia_source = M
            self._inertia = lambda _q: M
        self.reset()

    def reset(self) -> None:
        n = self.nv if self.actuated is None else self.actuated.size
        self._tau_buf = np.zeros((self.L, n))
        self._macc_buf = np.zeros((self.L, n))
        self._count = 0  # number of entries pushed
        self._prev: tuple[np.ndarray, ...] | None = None  # (q, v, a_ref, Mbar, tau) of step p-1
        self._prev2_q: np.ndarray | None = None
        self._acc_filt: np.ndarray | None = None
        self._rng = np.random.default_rng(self.seed)
        self.last_inertia = None
        self.last_u = np.zeros(n)

    def effective_inertia(self, M: np.ndarray) -> np.ndarray:
        """``M`` seen at the actuated coordinates (the Schur complement; ``M`` itself when
        every coordinate is actuated) [kg, kg·m²]."""
        if self.actuated is None:
            return M
        S, H = self.actuated, self._passive
        MSS, MSH, MHH = M[np.ix_(S, S)], M[np.ix_(S, H)], M[np.ix_(H, H)]
        return MSS - MSH @ np.linalg.solve(MHH, MSH.T)

    def _measure(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.noise_q > 0.0:
            q = pin.integrate(self.model, q, self._rng.normal(0.0, self.noise_q, self.nv))
        if self.noise_v > 0.0:
            v = v + self._rng.normal(0.0, self.noise_v, self.nv)
        return q, v

    def _acceleration_estimate(self, q: np.ndarray, v: np.ndarray) -> np.ndarray | None:
        """Estimate of the acceleration over the previous control step, or None."""
        if self._prev is None:
            return None
        q1, v1 = self._prev[0], self._prev[1]
        if self.estimator == "velocity":
            acc = (v - v1) / self.dt
        else:
            if self._prev2_q is None:
                return None
            d1 = pin.difference(self.model, q1, q)
            d0 = pin.difference(self.model, self._prev2_q, q1)
            acc = (d1 - d0) / (self.dt * self.dt)
        if self.alpha < 1.0:
            if self._acc_filt is None:
                self._acc_filt = acc
            else:
                self._acc_filt = self._acc_filt + self.alpha * (acc - self._acc_filt)
            acc = self._acc_filt
        return acc

    def step(self, q: np.ndarray, v: np.ndarray, ref: ReferenceSample, t: float) -> np.ndarray:
        self._check_state(q, v)
        q, v = self._measure(q, v)
        S = self.actuated
        if self._prev is not None:
            acc = self._acceleration_estimate(q, v)
            if acc is not None and S is not None:
                acc = acc[S]
            if acc is not None:
                _, _, a_ref1, M1, tau1 = self._prev
                slot = self._count % self.L
                self._tau_buf[slot] = tau1
                self._macc_buf[slot] = _kernels.matvec_of_difference(M1, acc, a_ref1)
                self._count += 1
        e, de = self.errors(q, v, ref)
        Mbar = self._inertia(q)
        if self._check_callable:
            Mbar = check_spd("inertia(q)", as_matrix("inertia(q)", Mbar, (self.nv, self.nv)))
            self._check_callable = False
        kp, kd, a_ref = self.kp, self.kd, ref.a
        if S is not None:
            Mbar = self.effective_inertia(Mbar)
            e, de, kp, kd, a_ref = e[S], de[S], kp[S], kd[S], a_ref[S]
        # entry of step p-L: pushed L pushes ago (read only once the buffer is full)
        slot = (self._count - self.L) % self.L
        tau, u = _kernels.tde_law(
            Mbar,
            e,
            de,
            kp,
            kd,
            self._tau_buf[slot],
            self._macc_buf[slot],
            self._count >= self.L,
        )  # τ = M̄u + τ(p−L) − M̄q̈̃(p−L), u = −K_D ė − K_P e
        if self._prev is not None:
            self._prev2_q = self._prev[0]
        self._prev = (q, v, a_ref, Mbar, tau)
        self.last_u = u
        if S is None:
            self.last_inertia = Mbar
            return tau
        self.last_inertia = None  # Lemma 1 of the full M does not apply to a subset
        full = np.zeros(self.nv)
        full[S] = tau
        return full

    def applied(self, tau: np.ndarray) -> None:
        """Keep the torque the plant actually received as :math:`\tau(p)` for the delayed term."""
        if self._prev is not None:
            q, v, a_ref, Mbar, _ = self._prev
            tau = np.array(tau, dtype=float)
            self._prev = (q, v, a_ref, Mbar, tau if self.actuated is None else tau[self.actuated])

    def delayed_entry(self, steps_back: int) -> tuple[np.ndarray, np.ndarray]:
        """The buffered ``(tau, Mbar·acc_error)`` of ``steps_back`` steps ago (1 ≤ steps_back ≤ L).

        Entry ``steps_back = 1`` is the step just before the last call.
        """
        if not 1 <= steps_back <= min(self.L, self._count):
            raise InvalidParameterError("steps_back", steps_back, f"1..{min(self.L, self._count)}")
        slot = (self._count - steps_back) % self.L
        return self._tau_buf[slot].copy(), self._macc_buf[slot].copy()
