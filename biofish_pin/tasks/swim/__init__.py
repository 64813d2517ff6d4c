"""Free swimming: the tail drives the fish (head unactuated) along a planar path.

Floors: :mod:`.cpg` (gait generator) and :mod:`.guidance` (paths, line of sight) →
:mod:`.scenario` (plant, joint-level TDE/PD, the closed loop, metrics) → :mod:`.analysis`
(steady straight swimming, Strouhal number) and :mod:`.report` (figures, replay file).
The Gymnasium environment is :mod:`biofish_pin.envs`.
"""

from ...guidance.planar import Circle, Lemniscate, LOSGuidance, Path, StraightLine
from .analysis import SteadySwim, steady_swim
from .cpg import GaitCommand, TailCPG
from .scenario import (
    MIN_TURN_RADIUS,
    SWIM_SCENARIO_VERSION,
    SwimOutcome,
    SwimScenario,
    SwimSetup,
    build_swim,
    run_swim,
)

__all__ = [
    "MIN_TURN_RADIUS",
    "SWIM_SCENARIO_VERSION",
    "Circle",
    "GaitCommand",
    "LOSGuidance",
    "Lemniscate",
    "Path",
    "SteadySwim",
    "StraightLine",
    "SwimOutcome",
    "SwimScenario",
    "SwimSetup",
    "TailCPG",
    "build_swim",
    "run_swim",
    "steady_swim",
]
