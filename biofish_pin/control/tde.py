r"""Time-delay estimation (TDE) control, paper eq. (16), in discrete time.

.. math::  \tau(p) = \bar M(p)\,u(p) - \bar M(p-L)\,\ddot{\tilde q}(p-L) + \tau(p-L),
   \qquad u = -K_D\dot{\tilde q} - K_P\tilde q,

with :math:`\gamma = L\,\Delta t` (control period :math:`\Delta t`).  The second
and third terms are the time-delayed estimate of the lumped unknown dynamics,
:math:`-\hat N(p) = \tau(p-L) - \bar M(p-L)\ddot{\tilde q}(p-L)`.

The law is built from four parts, each one concept and one module, so that a published
variant of TDE is one new part and not a copy of this class:

* the **acceleration estimate** of step :math:`p-1` from measurements
  (:mod:`~biofish_pin.control.acceleration`: velocity or position differences, low-pass),
  after seeded Gaussian measurement noise;
* the **delay line** (:mod:`~biofish_pin.control.delay`): :math:`\tau(p-1)` and
  :math:`\bar M(p-1)\ddot{\tilde q}(p-1)` are pushed into a ring buffer of length
  :math:`L` and the entry from :math:`L` steps back is read; until it is full,
  :math:`\tau = \bar M u` (no estimate yet);
* the **source of** :math:`\bar M`: a nominal plant (the nominal families), a matrix or a
  callable, optionally scaled online (:mod:`~biofish_pin.control.adaptation`);
* the **auxiliary law** :math:`u` (:mod:`~biofish_pin.control.auxiliary`): the paper's PD,
  or a sliding-mode, adaptive sliding-mode, super-twisting or terminal sliding-mode law.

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

from .._validation import as_gain, as_matrix, check_positive, check_spd, coordinate_indices
from ..exceptions import InvalidParameterError
from ..plant import Plant
from ..references.trajectories import ReferenceSample
from .acceleration import DifferenceEstimator
from .adaptation import GradientInertiaScale
from .auxiliary import AuxiliaryLaw, PDAuxiliary
from .base import Controller
from .delay import DelayBuffer, check_delay_steps


def schur_complement(M: np.ndarray, S: np.ndarray) -> np.ndarray:
    """The inertia :math:`M_{SS} - M_{SH}M_{HH}^{-1}M_{HS}` that coordinates ``S`` see when
    the others (H) receive no generalized force [kg, kg·m²]."""
    H = np.setdiff1d(np.arange(M.shape[0]), S)
    MSS, MSH, MHH = M[np.ix_(S, S)], M[np.ix_(S, H)], M[np.ix_(H, H)]
    return MSS - MSH @ np.linalg.solve(MHH, MSH.T)


class TDEController(Controller):
    """Time-delay estimation control: the paper's law (16) and, through its parts, the family.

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
        auxiliary: the desired-dynamics law :math:`u`
            (:mod:`~biofish_pin.control.auxiliary`; None: the paper's PD).
        adaptation: an online scale of :math:`\\bar M`
            (:class:`~biofish_pin.control.adaptation.GradientInertiaScale`; None: none).

    Raises:
        InvalidParameterError: a gain, period, delay, estimator or noise level out of
            range; an ``inertia`` that is not symmetric positive definite (a callable's
            first value is checked too); a delay whose buffer would not fit in memory.

    Attributes:
        last_inertia: :math:`\\bar M(p)` used at the last step.
        last_u: the auxiliary input :math:`u(p)` of the last step.
        buffer: the delay line (:class:`~biofish_pin.control.delay.DelayBuffer`).
    """

    reports_nominal_inertia = True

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
        auxiliary: AuxiliaryLaw | None = None,
        adaptation: GradientInertiaScale | None = None,
    ) -> None:
        super().__init__(model)
        n = self.nv
        self.commands_every_coordinate = actuated is None  # joint space: its own subset
        self.actuated: np.ndarray | None = None
        if actuated is not None:
            self.actuated = coordinate_indices("actuated", actuated, n)
        self.kp = as_gain("kp", kp, n)
        self.kd = as_gain("kd", kd, n)
        self.dt = check_positive("dt", dt)
        self.L = check_delay_steps(delay_steps, n)
        self.acceleration = DifferenceEstimator(model, self.dt, estimator, filter_time_constant)
        self.noise_q = check_positive("noise_q", noise_q, allow_zero=True)
        self.noise_v = check_positive("noise_v", noise_v, allow_zero=True)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise InvalidParameterError("seed", seed, "a non-negative integer")
        self.seed = int(seed)
        if auxiliary is not None and not isinstance(auxiliary, AuxiliaryLaw):
            raise InvalidParameterError("auxiliary", auxiliary, "an AuxiliaryLaw or None")
        self.auxiliary = PDAuxiliary() if auxiliary is None else auxiliary
        if adaptation is not None and not isinstance(adaptation, GradientInertiaScale):
            raise InvalidParameterError("adaptation", adaptation, "an GradientInertiaScale or None")
        self.adaptation = adaptation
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

    @property
    def size(self) -> int:
        """Number of coordinates the law runs on (nv, or the actuated ones)."""
        return self.nv if self.actuated is None else self.actuated.size

    def reset(self) -> None:
        m = self.size
        self.buffer = DelayBuffer(self.L, m)
        self.acceleration.reset()
        self.auxiliary.reset(m)
        if self.adaptation is not None:
            self.adaptation.reset(m, self.L)
        self._prev: tuple[np.ndarray, ...] | None = None  # (a_ref, Mbar, w = a_ref + u, tau) of p-1
        self._rng = np.random.default_rng(self.seed)
        self.last_inertia = None
        self.last_u = np.zeros(m)

    def effective_inertia(self, M: np.ndarray) -> np.ndarray:
        """``M`` seen at the actuated coordinates (the Schur complement; ``M`` itself when
        every coordinate is actuated) [kg, kg·m²]."""
        if self.actuated is None:
            return M
        return schur_complement(M, self.actuated)

    def _measure(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.noise_q > 0.0:
            q = pin.integrate(self.model, q, self._rng.normal(0.0, self.noise_q, self.nv))
        if self.noise_v > 0.0:
            v = v + self._rng.normal(0.0, self.noise_v, self.nv)
        return q, v

    def step(self, q: np.ndarray, v: np.ndarray, ref: ReferenceSample, t: float) -> np.ndarray:
        self._check_state(q, v)
        q, v = self._measure(q, v)
        S = self.actuated
        acc = self.acceleration(q, v)
        if acc is not None and self._prev is not None:
            if S is not None:
                acc = acc[S]
            a_ref1, M1, w1, tau1 = self._prev
            self.buffer.push(tau1, M1 @ (acc - a_ref1))
            if self.adaptation is not None:
                self.adaptation.update(acc, w1)
        e, de = self.errors(q, v, ref)
        M0 = self._inertia(q)
        if self._check_callable:
            M0 = check_spd("inertia(q)", as_matrix("inertia(q)", M0, (self.nv, self.nv)))
            self._check_callable = False
        kp, kd, a_ref = self.kp, self.kd, ref.a
        if S is not None:
            M0 = self.effective_inertia(M0)
            e, de, kp, kd, a_ref = e[S], de[S], kp[S], kd[S], a_ref[S]
        Mbar = M0 if self.adaptation is None else self.adaptation.scale[:, None] * M0
        u = self.auxiliary(e, de, kp, kd, self.dt)
        tau = Mbar @ u  # τ = M̄u + τ(p−L) − M̄q̈̃(p−L)
        if self.buffer.full:
            tau_d, macc_d = self.buffer.delayed()
            tau = tau + (tau_d - macc_d)
        self._prev = (a_ref, Mbar, a_ref + u, tau)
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
            a_ref, Mbar, w, _ = self._prev
            tau = np.array(tau, dtype=float)
            self._prev = (a_ref, Mbar, w, tau if self.actuated is None else tau[self.actuated])

    def delayed_entry(self, steps_back: int) -> tuple[np.ndarray, np.ndarray]:
        """The buffered ``(tau, Mbar·acc_error)`` of ``steps_back`` steps ago (1 ≤ steps_back ≤ L).

        Entry ``steps_back = 1`` is the step just before the last call.
        """
        tau, macc = self.buffer.delayed(steps_back)
        return tau.copy(), macc.copy()
