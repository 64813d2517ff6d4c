"""biofish_pin: a bio-mimetic robotic fish in Pinocchio, controlled by time-delay estimation.

The plant is ours (``docs/physics.md``), not the paper's exact one: the
paper's ref. [27] is unknown.

Floors (each imports only from the ones above it): ``registry`` / ``exceptions`` →
``model`` / ``dynamics`` → ``hydro`` (plug-in force models) → ``plant`` → ``reference`` /
``gait`` → ``control`` → the registries (``controllers``, ``force_models``, ``nominals``, ``references``) →
``loop`` / ``result`` → the backends (``loop_python``, ``compiled``) → ``simulation`` →
``scenario`` / ``metrics`` → ``report`` / ``reproduce`` / ``viewer`` / ``cli``.

Extending the project is one declaration: ``bf.controllers.register(...)`` (or an entry
point in the group ``biofish_pin.controllers``), and the same for ``force_models`` and
``nominals``.
"""

from __future__ import annotations

from . import (
    control,
    controllers,
    estimation,
    force_models,
    gait,
    hydro,
    integrators,
    metrics,
    model,
    nominals,
    references,
    registry,
    scaling,
    sensing,
    sensors,
    stability,
    vehicles,
)
from ._version import __version__
from .actuator import Actuator
from .control import ComputedTorquePD, PDController, TDEController, lemma1_margin, theorem1_report
from .dynamics import coriolis_matrix, gravity, kinetic_energy, mass_matrix, nle
from .exceptions import (
    BiofishError,
    DimensionError,
    InvalidParameterError,
    ModelLoadError,
    PluginError,
    ResetNeeded,
    SimulationDiverged,
    StudyError,
)
from .hydro import default_water, load_hydro_params
from .loop import LoopConfig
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
from .nominals import NominalFamily, NominalModel, parse_nominal
from .plant import Plant
from .reference import PaperReference, Reference, ReferenceSample, SinusoidReference
from .result import RunStatus, SimulationResult
from .scenario import PaperScenario, build_scenario
from .simulation import Simulator
from .vehicles import Vehicle

__all__ = [
    "LINK_NAMES",
    "PAPER_COORDINATES",
    "PAPER_ORDER",
    "URDF_PATH",
    "Actuator",
    "BiofishError",
    "ComputedTorquePD",
    "DimensionError",
    "InvalidParameterError",
    "LoopConfig",
    "ModelLoadError",
    "NominalFamily",
    "NominalModel",
    "PDController",
    "PaperReference",
    "PaperScenario",
    "Plant",
    "PluginError",
    "Reference",
    "ReferenceSample",
    "ResetNeeded",
    "RunStatus",
    "SimulationDiverged",
    "SimulationResult",
    "Simulator",
    "SinusoidReference",
    "StudyError",
    "TDEController",
    "Vehicle",
    "__version__",
    "build_scenario",
    "control",
    "controllers",
    "coriolis_matrix",
    "default_water",
    "estimation",
    "force_models",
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
    "nominals",
    "parse_nominal",
    "references",
    "registry",
    "scale_inertias",
    "scaled_urdf_xml",
    "scaling",
    "sensing",
    "sensors",
    "stability",
    "theorem1_report",
    "vehicles",
]
