r"""The acceleration estimate of time-delay estimation, from measured ``q`` and ``v``.

TDE never sees the plant's acceleration.  At control step :math:`p` it needs the
acceleration over step :math:`p-1` (the one the held :math:`\tau(p-1)` produced):

* ``"velocity"`` (default): backward difference :math:`(v(p) - v(p-1))/\Delta t`;
* ``"position"``: second difference
  :math:`[(q(p)\ominus q(p-1)) - (q(p-1)\ominus q(p-2))]/\Delta t^2` on the manifold;

optionally through a first-order low-pass :math:`a_f \leftarrow a_f + \alpha(a - a_f)`,
:math:`\alpha = \Delta t/(T_f + \Delta t)`.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .._validation import check_positive
from ..exceptions import InvalidParameterError

#: The difference estimators, in the compiled core's order.
ESTIMATORS = ("velocity", "position")


class DifferenceEstimator:
    """Acceleration by finite differences of the measured state [m/s², rad/s²].

    Args:
        model: the controlled model (``pin.difference`` on its configuration space).
        dt: control period Δt [s].
        kind: one of :data:`ESTIMATORS`.
        filter_time_constant: time constant :math:`T_f` of the low-pass [s] (None: none).

    Raises:
        InvalidParameterError: an unknown ``kind`` or a non-positive period or time constant.
    """

    def __init__(
        self,
        model: pin.Model,
        dt: float,
        kind: str = "velocity",
        filter_time_constant: float | None = None,
    ) -> None:
        if kind not in ESTIMATORS:
            raise InvalidParameterError("estimator", kind, f"one of {ESTIMATORS}")
        self.model, self.kind = model, kind
        self.dt = check_positive("dt", dt)
        self.alpha = 1.0
        if filter_time_constant is not None:
            tc = check_positive("filter_time_constant", filter_time_constant)
            self.alpha = self.dt / (tc + self.dt)
        self.reset()

    def reset(self) -> None:
        """Forget the past measurements and the filter state."""
        self._q1: np.ndarray | None = None
        self._q2: np.ndarray | None = None
        self._v1: np.ndarray | None = None
        self._filt: np.ndarray | None = None

    def __call__(self, q: np.ndarray, v: np.ndarray) -> np.ndarray | None:
        """Take the measurement of step :math:`p`; return the acceleration of step
        :math:`p-1`, or None while too few measurements were taken."""
        q1, q2, v1 = self._q1, self._q2, self._v1
        self._q2, self._q1, self._v1 = q1, q, v
        if q1 is None:
            return None
        if self.kind == "velocity":
            acc = (v - v1) / self.dt
        else:
            if q2 is None:
                return None
            d1 = pin.difference(self.model, q1, q)
            d0 = pin.difference(self.model, q2, q1)
            acc = (d1 - d0) / (self.dt * self.dt)
        if self.alpha < 1.0:
            self._filt = acc if self._filt is None else self._filt + self.alpha * (acc - self._filt)
            acc = self._filt
        return acc


class ProvidedAcceleration:
    """The acceleration of the step just finished, given from outside (an estimator that
    measures it, :mod:`biofish_pin.sensing.estimation`) [m/s², rad/s²]; None until it is given."""

    alpha = 1.0

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Forget the given value."""
        self.value: np.ndarray | None = None

    def __call__(self, q: np.ndarray, v: np.ndarray) -> np.ndarray | None:
        """The given acceleration (``q`` and ``v`` are not used)."""
        return self.value
