"""The reference registry: the paths that guidance follows, by name, built-ins and plug-ins.

>>> import biofish_pin as bf
>>> bf.paths.names()
('line', 'circle', 'lemniscate')

Each entry's factory is ``make(scenario) -> Path`` (:class:`~biofish_pin.guidance.planar.Path`):
``scenario`` is a :class:`~biofish_pin.tasks.swim.SwimScenario` (its ``length`` [m] and the sizes of
the paths in body lengths); the path starts where the vehicle starts (the origin, heading +x).
``biofish swim --path NAME``, ``SwimScenario(path=NAME)`` and the Gymnasium environments read
this registry; a third-party package adds a path with an entry point in the group
``biofish_pin.paths`` naming such a factory.
"""

from __future__ import annotations

from typing import Any

from ..registry import Entry, Registry
from .planar import Circle, Lemniscate, Path, StraightLine

#: The registry of reference paths (entry-point group ``biofish_pin.paths``).
registry = Registry(
    "path", "biofish_pin.paths", base=Path, adapt=lambda n, obj, o: Entry(n, obj, origin=o)
)


def make_line(s: Any) -> StraightLine:
    """Half a body length to the side of the start, along +x: a real approach."""
    L = s.length
    return StraightLine((0.0, 0.5 * L), 0.0)


def make_circle(s: Any) -> Circle:
    """A circle of ``s.radius`` body lengths through the origin, tangent to +x."""
    R = s.radius * s.length
    return Circle((0.0, R), R)


def make_lemniscate(s: Any) -> Lemniscate:
    """The paper's lemniscate (Table I, horizontal projection) scaled by ``s.lemniscate_scale``
    body lengths."""
    return Lemniscate((0.0, 0.0), s.lemniscate_scale * s.length)


#: The simulated time of a swim on a path whose entry gives none [s].
DEFAULT_DURATION = 30.0

# options["duration"]: the default simulated time [s], long enough for a lap (0.4 body
# lengths/s); options["guidance"]: the LOS gains tuned on the path (SwimScenario's defaults):
# integral LOS on the line and the circle (steady sideslip in a turn), plain LOS on the
# lemniscate (its turns change sign).  With them the default swims reach a cross-track RMS
# of 0.029, 0.021 and 0.067 body lengths (docs/free_swimming.md).
#: Integral LOS, tuned on the line and the circle: lookahead Δ [body lengths] and σ.
INTEGRAL_LOS = {"lookahead": 3.5, "cross_track_integral": 0.07}
#: Plain LOS, for paths whose turns change sign.
PLAIN_LOS = {"lookahead": 2.0, "cross_track_integral": 0.0}

registry.register(
    name="line",
    label="Line",
    factory=make_line,
    cls=StraightLine,
    doc="a straight line half a body length to the side of the start",
    options={"duration": 40.0, "guidance": INTEGRAL_LOS},
)
registry.register(
    name="circle",
    label="Circle",
    factory=make_circle,
    cls=Circle,
    doc="a circle through the start, tangent to +x",
    options={"duration": 80.0, "guidance": INTEGRAL_LOS},
)
registry.register(
    name="lemniscate",
    label="Lemniscate",
    factory=make_lemniscate,
    cls=Lemniscate,
    doc="the paper's lemniscate (Table I, horizontal projection), scaled to the vehicle's turn",
    options={"duration": 1850.0, "guidance": PLAIN_LOS},
)


def default_duration(name: str) -> float:
    """The default simulated time of a swim along path ``name`` [s]."""
    return float(registry.get(name).options.get("duration", DEFAULT_DURATION))


#: ``names()``, ``get(name)``, ``register(...)``, ...: the registry's methods at module level
names, get, register, unregister, build, label = registry.api()

__all__ = [
    "DEFAULT_DURATION",
    "build",
    "default_duration",
    "get",
    "label",
    "names",
    "register",
    "registry",
    "unregister",
]
