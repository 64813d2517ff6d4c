r"""Lifting surfaces in gz-sim's LiftDrag form: lift, drag and pitching moment with stall.

A surface on a link has a centre of pressure :math:`p`, a forward (chord) axis :math:`f` and an
upward axis :math:`n` in the link frame, an area :math:`A` and its coefficients. At the water's
velocity at :math:`p` relative to the surface, :math:`u = \nu_r + \omega\times p` (link axes),
gz-sim's ``LiftDrag`` system (``src/systems/lift_drag``) computes, with the span
:math:`s = f\times n` and the sweep :math:`\sin\beta = s\cdot\hat u`:

* the velocity in the lift-drag plane :math:`u_\perp = u - (u\cdot s)s`, the drag direction
  :math:`-\hat u_\perp`, the lift direction :math:`\ell = \widehat{s\times u_\perp}`;
* the angle of attack :math:`\alpha = \alpha_0 \pm \arccos(\ell\cdot n)` (plus where
  :math:`\ell\cdot f \ge 0`), brought into :math:`[-\pi/2, \pi/2]`;
* :math:`C_L = C_{L\alpha}\alpha\cos^2\beta` up to the stall :math:`|\alpha| \le
  \alpha_{stall}`, past it :math:`(\pm C_{L\alpha}\alpha_{stall} + C_{L\alpha,stall}(\alpha \mp
  \alpha_{stall}))\cos^2\beta` kept on the side of its sign; :math:`C_D` the same with
  :math:`C_{D\alpha}`, made positive; :math:`C_M` the same with :math:`C_{M\alpha}`;
* the force :math:`q A (C_L\ell - |C_D|\hat u_\perp)` at :math:`p` and the moment
  :math:`q A C_M s`, :math:`q = \tfrac12\rho|u_\perp|^2`.

Below 0.01 m/s, or (a surface that is not ``reversible``) with the flow from behind
(:math:`f\cdot u \le 0`), the surface makes nothing, as in gz. It is passive: a control joint
(gz's ``control_joint_name``) is not read; a fin of :mod:`biofish_pin.actuators` is the
actuated surface.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..exceptions import InvalidParameterError
from .base import ForceModel
from .context import FluidContext


@dataclass(frozen=True)
class LiftDragSurface:
    """A gz-sim LiftDrag surface (module docstring).

    Attributes:
        link: the link it acts on.
        cp: the centre of pressure in the link frame [m].
        forward, upward: the surface's forward and upward unit vectors in the link frame.
        area: its area [m²].
        a0: zero-lift angle of attack [rad]; cla, cda, cma: lift, drag and moment slopes
            [1/rad]; alpha_stall: the stall angle [rad]; cla_stall, cda_stall, cma_stall: the
            slopes past it [1/rad].
        fluid_density: ρ [kg/m³].
        reversible: the surface works with the flow from behind too (gz ``reversible``).
    """

    link: str
    cp: np.ndarray
    forward: np.ndarray
    upward: np.ndarray
    area: float
    a0: float = 0.0
    cla: float = 1.0
    cda: float = 0.01
    alpha_stall: float = 0.5 * math.pi
    cla_stall: float = 0.0
    cda_stall: float = 1.0
    fluid_density: float = 1.2
    cma: float = 0.0
    cma_stall: float = 0.0
    reversible: bool = False

    def frame(self, index: int) -> str:
        """The name of the operational frame at its centre of pressure (``index``: its place
        among the vehicle's surfaces)."""
        return f"{self.link}_lift_drag_{index}"


def _stalled(slope: float, stall_slope: float, alpha: float, stall: float, cos2: float) -> float:
    """gz's piecewise coefficient: linear up to the stall, ``stall_slope`` past it."""
    if alpha > stall:
        return (slope * stall + stall_slope * (alpha - stall)) * cos2
    if alpha < -stall:
        return (-slope * stall + stall_slope * (alpha + stall)) * cos2
    return slope * alpha * cos2


def surface_wrench(s: LiftDragSurface, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The force [N] at the centre of pressure and the moment [N·m], in the link frame, of
    surface ``s`` in the water's relative velocity ``u`` at it [m/s] (module docstring)."""
    zero = np.zeros(3)
    speed = math.sqrt(float(u @ u))
    if speed <= 0.01 or (not s.reversible and float(s.forward @ u) <= 0.0):
        return zero, zero
    span = np.cross(s.forward, s.upward)
    span = span / math.sqrt(float(span @ span))
    sin_sweep = min(max(float(span @ u) / speed, -1.0), 1.0)
    cos2 = 1.0 - sin_sweep * sin_sweep
    in_plane = u - float(u @ span) * span
    plane_speed = math.sqrt(float(in_plane @ in_plane))
    if plane_speed == 0.0:
        return zero, zero
    drag_dir = -in_plane / plane_speed
    lift = np.cross(span, in_plane)
    lift = lift / math.sqrt(float(lift @ lift))
    cos_alpha = min(max(float(lift @ s.upward), -1.0), 1.0)
    alpha = (
        s.a0 + math.acos(cos_alpha)
        if float(lift @ s.forward) >= 0.0
        else (s.a0 - math.acos(cos_alpha))
    )
    while abs(alpha) > 0.5 * math.pi:
        alpha = alpha - math.pi if alpha > 0 else alpha + math.pi
    q = 0.5 * s.fluid_density * plane_speed * plane_speed
    cl = _stalled(s.cla, s.cla_stall, alpha, s.alpha_stall, cos2)
    cm = _stalled(s.cma, s.cma_stall, alpha, s.alpha_stall, cos2)
    if alpha > s.alpha_stall:
        cl, cm = max(0.0, cl), max(0.0, cm)
    elif alpha < -s.alpha_stall:
        cl, cm = min(0.0, cl), min(0.0, cm)
    cd = abs(_stalled(s.cda, s.cda_stall, alpha, s.alpha_stall, cos2))
    force = cl * q * s.area * lift + cd * q * s.area * drag_dir
    return force, cm * q * s.area * span


class LiftDrag(ForceModel):
    """The lift, drag and moment of a vehicle's LiftDrag surfaces (module docstring).

    Args:
        surfaces: the surfaces; the model must have a frame at each centre of pressure,
            named :meth:`LiftDragSurface.frame` (a vehicle read from SDF has them).
        factor: a factor on every coefficient (the nominal model's ``scaled``).
    """

    def __init__(self, surfaces: tuple[LiftDragSurface, ...], factor: float = 1.0) -> None:
        if not surfaces or not all(isinstance(s, LiftDragSurface) for s in surfaces):
            raise InvalidParameterError("surfaces", surfaces, "one LiftDragSurface or more")
        self.surfaces = tuple(surfaces)
        self.factor = float(factor)
        self.frames = tuple(s.frame(i) for i, s in enumerate(self.surfaces))
        self.enabled = True

    def force(self, ctx: FluidContext, t: float) -> np.ndarray:
        out = np.zeros(ctx.model.nv)
        for s, name in zip(self.surfaces, self.frames, strict=True):
            f, m = surface_wrench(s, ctx.frame_vr[name][:3])
            J = ctx.frame_J[name]
            out += self.factor * (J[:3].T @ f + J[3:].T @ m)
        return out

    def scaled(self, s: float) -> LiftDrag:
        return LiftDrag(self.surfaces, self.factor * s)

    def __repr__(self) -> str:
        return f"LiftDrag({len(self.surfaces)} surface(s))"
