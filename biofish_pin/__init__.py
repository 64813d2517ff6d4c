"""biofish_pin: a bio-mimetic robotic fish in Pinocchio, controlled by time-delay estimation.

The plant is ours (``docs/physics.md``), not the paper's exact one: the
paper's ref. [27] is unknown.

Floors (each imports only from the ones above it): ``model`` / ``dynamics`` →
``hydro`` (plug-in force models) → ``plant`` → ``reference`` / ``gait`` → ``control`` →
``simulation`` →
``scenario`` / ``metrics`` → ``report`` / ``reproduce`` / ``viewer`` / ``cli``.
"""

from __future__ import annotations

from . import control, gait, hydro, integrators, metrics, model, scaling
from ._version import __version__
from .control import ComputedTorquePD, PDController, TDEController, lemma1_margin, theorem1_report
from .dynamics import coriolis_matrix, gravity, kinetic_energy, mass_matrix, nle
from .exceptions import (
    BiofishError,
    DimensionError,
    InvalidParameterError,
    ModelLoadError,
    SimulationDiverged,
    StudyError,
)
from .hydro import default_water, load_hydro_params
from .model import (
    LINK_NAMES,
    PAPER_COORDINATES,
    PAPER_ORDER,
    URDF_PATH,
    head_configuration,
    head_pose,
    load,
    scale_inertias,
    scaled_urdf_xml,
)
from .nominal import NominalFamily, NominalModel, parse_nominal
from .plant import Plant
from .reference import PaperReference, Reference, ReferenceSample, SinusoidReference
from .scenario import PaperScenario, build_scenario
from .simulation import SimulationResult, Simulator

__all__ = [
    "LINK_NAMES",
    "PAPER_COORDINATES",
    "PAPER_ORDER",
    "URDF_PATH",
    "BiofishError",
    "ComputedTorquePD",
    "DimensionError",
    "InvalidParameterError",
    "ModelLoadError",
    "NominalFamily",
    "NominalModel",
    "PDController",
    "PaperReference",
    "PaperScenario",
    "Plant",
    "Reference",
    "ReferenceSample",
    "SimulationDiverged",
    "SimulationResult",
    "Simulator",
    "SinusoidReference",
    "StudyError",
    "TDEController",
    "__version__",
    "build_scenario",
    "control",
    "coriolis_matrix",
    "default_water",
    "gait",
    "gravity",
    "head_configuration",
    "head_pose",
    "hydro",
    "integrators",
    "kinetic_energy",
    "lemma1_margin",
    "load",
    "load_hydro_params",
    "mass_matrix",
    "metrics",
    "model",
    "nle",
    "parse_nominal",
    "scale_inertias",
    "scaled_urdf_xml",
    "scaling",
    "theorem1_report",
]
