r"""The actuators: what torque the plant actually receives for a commanded one.

One :class:`Actuator` owns every actuation effect between a controller's command
:math:`\tau_c` and the generalized force :math:`\tau` that enters the plant, per
coordinate, applied in this order on each plant step of length :math:`h`:

1. **bandwidth** (optional first-order lag, time constant :math:`T` [s]), integrated
   exactly over the step: :math:`\tau \leftarrow \tau + (1 - e^{-h/T})(\tau_c - \tau)`;
2. **rate limit** (optional, :math:`\dot\tau_{max}` [N/s, N·m/s]): the change over the
   step is clipped to :math:`\pm\dot\tau_{max} h`;
3. **saturation** :math:`|\tau| \le \tau_{max}` [N, N·m] (``inf``: unlimited).

Without lag and rate limit the actuator is a pure saturation, applied to the
command held over the control period.  The simulator reports the torque
*actually applied*, averaged over each control period, to the controller
(:meth:`~biofish_pin.control.base.Controller.applied`), so a time-delay
estimate is built from the torque the plant received, never from a command it
did not get.

:meth:`Actuator.from_model` takes the limits from the URDF ``effort`` attributes
(``model.effortLimit``); the floating base has none in the URDF, so its six
coordinates are unlimited unless ``base_limit`` is given.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ._validation import as_vector, check_positive, real_array
from .exceptions import DimensionError, InvalidParameterError

#: Largest number of actuated coordinates accepted (a guard against absurd sizes).
MAX_NV = 10_000

#: ``model.effortLimit`` entries at or above this mean "no limit in the URDF".
_NO_LIMIT = 1e300


def _limits(name: str, value: ArrayLike, nv: int) -> np.ndarray:
    """A non-negative per-coordinate limit; a scalar is broadcast, ``inf`` means none."""
    x = real_array(name, value)
    if x.ndim == 0:
        x = np.full(nv, float(x))
    if x.shape != (nv,):
        raise DimensionError(name, x.shape, (nv,))
    if np.isnan(x).any() or (x <= 0.0).any():
        raise InvalidParameterError(name, value, "limits > 0 per coordinate (inf: none)")
    return x.copy()


class Actuator:
    """Saturation, optional rate limit and optional first-order bandwidth, per coordinate.

    Args:
        nv: number of actuated coordinates (the model's ``nv``).
        limits: :math:`\\tau_{max}` ``(nv,)`` or a scalar [N, N·m]; None or ``inf``: unlimited.
        rate_limit: :math:`\\dot\\tau_{max}` ``(nv,)`` or a scalar [N/s, N·m/s]; None: none.
        time_constant: first-order lag :math:`T` [s]; None: no lag.
        passive: coordinates with no actuator at all (e.g. the six base coordinates of a
            free-swimming fish): their torque is exactly zero whatever the command.

    Attributes:
        limits, rate_limit: the per-coordinate arrays (``inf`` where unlimited).
        passive: boolean mask ``(nv,)`` of the unactuated coordinates.
        state: the torque currently applied [N, N·m] (``(nv,)``).
    """

    def __init__(
        self,
        nv: int,
        *,
        limits: ArrayLike | None = None,
        rate_limit: ArrayLike | None = None,
        time_constant: float | None = None,
        passive: ArrayLike | None = None,
    ) -> None:
        if isinstance(nv, bool) or not isinstance(nv, (int, np.integer)) or not 1 <= nv <= MAX_NV:
            raise InvalidParameterError("nv", nv, f"an integer in 1..{MAX_NV}")
        self.nv = int(nv)
        self.limits = np.full(nv, np.inf) if limits is None else _limits("limits", limits, nv)
        self.rate_limit = (
            np.full(nv, np.inf) if rate_limit is None else _limits("rate_limit", rate_limit, nv)
        )
        self.time_constant = (
            None if time_constant is None else check_positive("time_constant", time_constant)
        )
        self.passive = np.zeros(nv, dtype=bool)
        if passive is not None:
            idx = np.asarray(passive)
            if idx.dtype.kind not in "iu" or idx.ndim != 1 or not np.all((idx >= 0) & (idx < nv)):
                raise InvalidParameterError(
                    "passive", passive, f"a list of coordinate indices in 0..{nv - 1}"
                )
            self.passive[idx] = True
        self.saturates = bool(np.isfinite(self.limits).any() or self.passive.any())
        self.dynamic = self.time_constant is not None or bool(np.isfinite(self.rate_limit).any())
        self.state = np.zeros(nv)

    @classmethod
    def from_model(
        cls,
        model: pin.Model,
        *,
        base_limit: ArrayLike | None = None,
        rate_limit: ArrayLike | None = None,
        time_constant: float | None = None,
    ) -> Actuator:
        """Limits from the URDF efforts (``model.effortLimit``); unlimited where it has none.

        Args:
            base_limit: limit on the coordinates without a URDF effort (the floating
                base) [N, N·m]; None leaves them unlimited.
        """
        eff = np.array(model.effortLimit, dtype=float)
        free = eff >= _NO_LIMIT
        eff[free] = np.inf
        if base_limit is not None:
            eff[free] = _limits("base_limit", base_limit, model.nv)[free]
        return cls(model.nv, limits=eff, rate_limit=rate_limit, time_constant=time_constant)

    @property
    def ideal(self) -> bool:
        """True when the actuator passes every command through unchanged."""
        return not (self.saturates or self.dynamic)

    def reset(self, tau0: ArrayLike | None = None) -> None:
        """Set the applied torque (default zero) [N, N·m]."""
        self.state = np.zeros(self.nv) if tau0 is None else as_vector("tau0", tau0, self.nv).copy()

    def step(self, tau_cmd: np.ndarray, h: float) -> np.ndarray:
        """The torque applied over the next plant step of ``h`` [s] under command ``tau_cmd``."""
        if not self.dynamic:
            tau = np.minimum(np.maximum(tau_cmd, -self.limits), self.limits)
            if self.passive.any():
                tau[self.passive] = 0.0
            self.state = tau
            return tau
        prev = self.state
        target = tau_cmd
        if self.time_constant is not None:
            target = prev + (1.0 - math.exp(-h / self.time_constant)) * (tau_cmd - prev)
        dmax = self.rate_limit * h
        tau = prev + np.minimum(np.maximum(target - prev, -dmax), dmax)
        tau = np.minimum(np.maximum(tau, -self.limits), self.limits)
        if self.passive.any():
            tau[self.passive] = 0.0
        self.state = tau
        return tau

    def describe(self) -> str:
        """One line saying which limits are enforced."""
        parts = []
        if np.isfinite(self.limits).any():
            limited = np.flatnonzero(np.isfinite(self.limits))
            values = sorted({f"{self.limits[i]:.4g}" for i in limited})
            free = self.nv - limited.size
            parts.append(
                f"|τ| ≤ {' / '.join(values)} [N, N·m] on coordinate(s) "
                + ", ".join(str(i) for i in limited)
                + (f"; {free} coordinate(s) unlimited" if free else "")
            )
        if self.passive.any():
            parts.append(
                "τ = 0 exactly on the unactuated coordinate(s) "
                + ", ".join(str(i) for i in np.flatnonzero(self.passive))
            )
        if np.isfinite(self.rate_limit).any():
            parts.append("rate-limited")
        if self.time_constant is not None:
            parts.append(f"first-order lag {self.time_constant:g} s")
        return "; ".join(parts) if parts else "ideal (no limits)"

    def __repr__(self) -> str:
        return f"Actuator({self.describe()})"
