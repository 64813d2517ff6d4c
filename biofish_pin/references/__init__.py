"""Reference trajectories in a model's own coordinates, with analytic rates and accelerations.

:mod:`.trajectories` holds the references (:class:`Reference`, the stateful kind a backend
advances in blocks, a sinusoid, the paper's lemniscate for the base with an optional joint
gait); :mod:`.gait` holds the sinusoidal joint gait and its fit to a travelling body wave.
"""

from .gait import TailGait, fit_tail_gait
from .trajectories import (
    ConstantReference,
    PaperReference,
    Reference,
    ReferenceSample,
    SinusoidReference,
    StatefulReference,
)

__all__ = [
    "ConstantReference",
    "PaperReference",
    "Reference",
    "ReferenceSample",
    "SinusoidReference",
    "StatefulReference",
    "TailGait",
    "fit_tail_gait",
]
