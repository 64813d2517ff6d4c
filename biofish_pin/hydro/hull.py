r"""A slender hull's lift and drag at its angle of attack, and its cross-flow drag.

Both act on one link (the hull, :class:`~biofish_pin.hydro.params.HullParams`) at its centre
frame, on its velocity relative to the water :math:`\nu_r = [u, v, w, p, q, r]`.

:class:`HullLiftDrag`: the hull as a wing of span :math:`d` and area :math:`S` (aspect ratio
:math:`A_R = d^2/S`) at the angle of attack :math:`\alpha = \operatorname{atan2}(w, u)`, with
the lift slope :math:`C_{L\alpha} = \pi A_R / (1 + \sqrt{1 + (A_R/2)^2})`, lift
:math:`C_L = C_{L\alpha}\alpha`, drag :math:`C_D = C_{D0} + C_L^2/(\pi e A_R)` (Beard and
McLain 2012; Fossen 2021, §8.4.2, ``forceLiftDrag``), at the speed :math:`U_r = |\nu_{r,1:3}|`:

.. math::  X = -\cos\alpha\,F_D + \sin\alpha\,F_L,\qquad Z = -\sin\alpha\,F_D - \cos\alpha\,F_L,
           \qquad F_{D,L} = \tfrac12\rho U_r^2 S\,C_{D,L}.

(The formula has the same form in Fossen's z-down axes and in z-up ones: :math:`w` and
:math:`Z` change sign together.)

:class:`CrossFlowDrag`: strip theory along the hull (Fossen 2021, §6.7, ``crossFlowDrag``):
each section at :math:`x` meets the sideways flow :math:`v + x r` with the 2-D drag
coefficient :math:`C_{D,2D}` on its draft :math:`T = d`,

.. math::  Y = -\tfrac12\rho T C_{D,2D}\int_{-L/2}^{L/2} |v + xr|(v + xr)\,dx, \qquad
           N = -\tfrac12\rho T C_{D,2D}\int_{-L/2}^{L/2} x\,|v + xr|(v + xr)\,dx.

The integrand is a quadratic (a cubic for :math:`N`) on each side of the point where
:math:`v + xr` changes sign, so a two-point Gauss rule on each side is exact
(``crossflow_sum="exact"``); ``"pvs"`` sums PVS's 21 stations instead.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from ..exceptions import InvalidParameterError
from .base import ForceModel
from .context import FluidContext
from .params import HullParams, HydroParams

_GAUSS = (0.5 - 0.5 / math.sqrt(3.0), 0.5 + 0.5 / math.sqrt(3.0))  # on [0, 1]


def crossflow_integrals(v: float, r: float, length: float, how: str) -> tuple[float, float]:
    """:math:`\\int |v + xr|(v + xr)\\,dx` and :math:`\\int x|v + xr|(v + xr)\\,dx` over
    :math:`[-L/2, L/2]` (module docstring: exact, or PVS's sum)."""
    if how == "pvs":
        dx = length / 20.0
        y = n = 0.0
        x = -0.5 * length
        for _ in range(21):
            s = v + x * r
            y += abs(s) * s * dx
            n += x * abs(s) * s * dx
            x += dx
        return y, n
    a, b = -0.5 * length, 0.5 * length
    cuts = [a, b]
    if r != 0.0 and a < -v / r < b:
        cuts.insert(1, -v / r)
    y = n = 0.0
    for lo, hi in itertools.pairwise(cuts):
        width = hi - lo
        for g in _GAUSS:
            x = lo + g * width
            s = v + x * r
            y += 0.5 * width * abs(s) * s
            n += 0.5 * width * x * abs(s) * s
    return y, n


class _HullModel(ForceModel):
    """A force model on the hull link of a vehicle with a ``[hull]`` table."""

    def __init__(self, params: HydroParams) -> None:
        if params.hull is None:
            raise InvalidParameterError("hull", None, "a vehicle with a [hull] table")
        if params.hull.link not in params.link_names:
            raise InvalidParameterError(
                "hull.link", params.hull.link, f"a wetted link, one of {list(params.link_names)}"
            )
        self.params = params
        self.hull: HullParams = params.hull
        self.index = params.link_names.index(params.hull.link)
        self.enabled = True

    def wrench(self, vr: np.ndarray) -> np.ndarray:
        """The hull's wrench in its centre frame [N, N·m] at the relative twist ``vr``."""
        raise NotImplementedError

    def force(self, ctx: FluidContext, t: float) -> np.ndarray:
        k = self.index
        return ctx.J[k].T @ self.wrench(ctx.vr[k])

    def scaled(self, s: float) -> _HullModel:
        return type(self)(self.params.scaled(s))


class HullLiftDrag(_HullModel):
    """The hull's lift and drag at its angle of attack (module docstring)."""

    def wrench(self, vr: np.ndarray) -> np.ndarray:
        h, rho = self.hull, self.params.density
        u, w = float(vr[0]), float(vr[2])
        speed2 = u * u + float(vr[1]) ** 2 + w * w
        out = np.zeros(6)
        if speed2 == 0.0:
            return out
        alpha = math.atan2(w, u)
        aspect = h.diameter**2 / h.area
        cl = math.pi * aspect / (1.0 + math.sqrt(1.0 + (0.5 * aspect) ** 2)) * alpha
        cd = h.parasitic_drag + cl * cl / (math.pi * h.oswald * aspect)
        q = 0.5 * rho * speed2 * h.area * h.factor
        drag, lift = q * cd, q * cl
        out[0] = -math.cos(alpha) * drag + math.sin(alpha) * lift
        out[2] = -math.sin(alpha) * drag - math.cos(alpha) * lift
        return out

    def __repr__(self) -> str:
        return f"HullLiftDrag(link={self.hull.link!r}, S={self.hull.area:g} m²)"


class CrossFlowDrag(_HullModel):
    """The hull's cross-flow drag by strip theory (module docstring)."""

    def wrench(self, vr: np.ndarray) -> np.ndarray:
        h = self.hull
        y, n = crossflow_integrals(float(vr[1]), float(vr[5]), h.length, h.crossflow_sum)
        c = -0.5 * self.params.density * h.diameter * h.crossflow_drag * h.factor
        out = np.zeros(6)
        out[1], out[5] = c * y, c * n
        return out

    def __repr__(self) -> str:
        return f"CrossFlowDrag(link={self.hull.link!r}, C_D,2D={self.hull.crossflow_drag:g})"
