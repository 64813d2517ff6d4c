"""biofish_pin: a bio-mimetic robotic fish in Pinocchio, controlled by time-delay estimation.

The plant is ours (``shared/PHYSICS.md``), not the paper's exact one: the
paper's ref. [27] is unknown.
"""

from __future__ import annotations

from .dynamics import coriolis_matrix, gravity, kinetic_energy, mass_matrix, nle
from .exceptions import (
    BiofishError,
    DimensionError,
    InvalidParameterError,
    ModelLoadError,
    SimulationDiverged,
)
from .model import (
    LINK_NAMES,
    PAPER_COORDINATES,
    PAPER_ORDER,
    URDF_PATH,
    head_configuration,
    head_pose,
    load,
    scaled_urdf_xml,
)

__version__ = "0.1.0"

__all__ = [
    "LINK_NAMES",
    "PAPER_COORDINATES",
    "PAPER_ORDER",
    "URDF_PATH",
    "BiofishError",
    "DimensionError",
    "InvalidParameterError",
    "ModelLoadError",
    "SimulationDiverged",
    "__version__",
    "coriolis_matrix",
    "gravity",
    "head_configuration",
    "head_pose",
    "kinetic_energy",
    "load",
    "mass_matrix",
    "nle",
    "scaled_urdf_xml",
]
