r"""Nominal-model families: what the controller believes the vehicle to be.

TDE needs only :math:`\bar M`; Lemma 1 asks that :math:`\|M^{-1}(q)\bar M(q) - I\| < 1`
along the trajectory.  The paper's nominal (every parameter at 80 %) makes that margin
:math:`|0.8 - 1| = 0.2` at every state, by construction.  These families make it a real
check:

=========================================  ==================================================
``uniform:s``                              every mass, inertia and coefficient × s (paper:
                                           ``uniform:0.8``); margin exactly :math:`|s-1|`
``split:rigid=a,added_mass=b,damping=c,``  separate factors on the rigid-body masses and
``restoring=d``                            inertias, the added mass (fin virtual mass
                                           included), the damping and the buoyancy (omitted
                                           factors are 1); the margin varies along the run
``constant:s``                             :math:`\bar M = s\,M_{aug}(q_0)`, a constant matrix
``diagonal:s``                             :math:`\bar M = s\,\mathrm{diag}(M_{aug}(q_0))`
``rigid_only:s``                           the nominal knows no water: :math:`\bar M = s\,M_{rb}(q)`
=========================================  ==================================================

:math:`M_{aug} = M_{rb} + M_A` is the true plant's mass matrix with its added mass.  CTC-PD
uses the same family: its mass matrix is :math:`\bar M` and its bias that of the family's
nominal plant (for ``constant`` and ``diagonal``: the bias of ``uniform:s``).

The families are a registry (``bf.nominals.names()``, ``get``, ``register``); a third-party
package adds one through an entry point in the group ``biofish_pin.nominals`` naming a factory
``make(family, root, length, params, true_plant, q0) -> NominalModel`` (the arguments of
:meth:`NominalFamily.build`; ``family.scale`` is the factor after ``name:``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from .exceptions import InvalidParameterError
from .hydro import default_water
from .hydro.params import HydroParams
from .model import scale_inertias
from .plant import Plant
from .registry import Entry, Param, Registry

#: The factors of ``split`` (each defaults to 1).
SPLIT_PARTS = ("rigid", "added_mass", "damping", "restoring")


@dataclass(frozen=True)
class NominalModel:
    """A family member built for one vehicle.

    Attributes:
        plant: the nominal plant (mass matrix and bias terms for CTC-PD; M̄ for TDE
            unless ``inertia`` is a matrix).
        inertia: what TDE uses as M̄: ``plant`` or a constant ``(nv, nv)`` matrix [kg, kg·m²].
    """

    plant: Plant
    inertia: Plant | np.ndarray

    @property
    def constant(self) -> np.ndarray | None:
        """The constant M̄, or None when it depends on q."""
        return None if isinstance(self.inertia, Plant) else self.inertia


def _factor(name: str, value: object) -> float:
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InvalidParameterError(name, value, "a positive number") from None
    if not math.isfinite(x) or x <= 0.0:
        raise InvalidParameterError(name, value, "a finite positive number")
    return x


def _text(x: float) -> str:
    r = repr(float(x))
    return r[:-2] if r.endswith(".0") else r


@dataclass(frozen=True)
class NominalFamily:
    """One nominal model of a family (see the module table); build with :meth:`build`.

    Attributes:
        kind: a registered family (``bf.nominals.names()``).
        scale: the factor ``s`` (``uniform``, ``constant``, ``diagonal``, ``rigid_only``).
        parts: the ``split`` factors, a dict over :data:`SPLIT_PARTS`.
    """

    kind: str = "uniform"
    scale: float = 0.8
    parts: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        entry = registry.get(self.kind)
        object.__setattr__(self, "kind", entry.name)
        names = entry.options.get("parts")
        if names:
            unknown = sorted(set(self.parts) - set(names))
            if unknown:
                raise InvalidParameterError(
                    "nominal", f"{self.kind}:{unknown[0]}=…", f"{self.kind} factors among {names}"
                )
            full = {k: _factor(f"nominal {self.kind} {k}", self.parts.get(k, 1.0)) for k in names}
            object.__setattr__(self, "parts", full)
            object.__setattr__(self, "scale", math.nan)
        else:
            if self.parts:
                raise InvalidParameterError("nominal", self.parts, f"no factors for {self.kind}")
            object.__setattr__(self, "scale", _factor(f"nominal {self.kind} scale", self.scale))

    def __str__(self) -> str:
        # the shortest text that reads back as the same float: two factors that differ in
        # the 7th digit are two families (and two sweep digests)
        if self.parts:
            return f"{self.kind}:" + ",".join(f"{k}={_text(self.parts[k])}" for k in self.parts)
        return f"{self.kind}:{_text(self.scale)}"

    def __hash__(self) -> int:
        return hash(str(self))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, NominalFamily) and str(self) == str(other)

    def build(
        self,
        root: str,
        length: float,
        params: HydroParams,
        true_plant: Plant,
        q0: np.ndarray,
    ) -> NominalModel:
        """The nominal of this family for a vehicle.

        Args:
            root: ``"euler"`` or ``"freeflyer"`` (the true plant's; kept for plug-in factories).
            length: vehicle length [m].
            params: the true hydrodynamic parameters of that vehicle.
            true_plant: the true plant (for ``constant``/``diagonal``: M_aug(q0)).
            q0: the initial configuration [m, rad] (``constant``/``diagonal``).
        """
        model = registry.get(self.kind).factory(self, root, length, params, true_plant, q0)
        if not isinstance(model, NominalModel):
            raise InvalidParameterError(
                "nominal",
                str(self),
                f"a family whose factory returns a NominalModel, not {model!r}",
            )
        return model


def _scaled_robot(true_plant: Plant, scale: float) -> Any:
    """The true plant's robot with every mass and rotational inertia times ``scale``."""
    model = scale_inertias(true_plant.model, scale)
    robot = true_plant.robot
    if isinstance(robot, pin.RobotWrapper):
        return pin.RobotWrapper(model, robot.collision_model, robot.visual_model)
    return model


def _split(
    f: NominalFamily, root: str, length: float, params: HydroParams, true_plant: Plant, q0: Any
) -> NominalModel:
    p = f.parts
    water = default_water(
        params.scaled_parts(
            added_mass=p["added_mass"], damping=p["damping"], restoring=p["restoring"]
        )
    )
    plant = Plant(_scaled_robot(true_plant, p["rigid"]), water)
    return NominalModel(plant, plant)


def _rigid_only(
    f: NominalFamily, root: str, length: float, params: HydroParams, true_plant: Plant, q0: Any
) -> NominalModel:
    plant = Plant(_scaled_robot(true_plant, f.scale))
    return NominalModel(plant, plant)


def _uniform(
    f: NominalFamily, root: str, length: float, params: HydroParams, true_plant: Plant, q0: Any
) -> NominalModel:
    plant = Plant(_scaled_robot(true_plant, f.scale), default_water(params.scaled(f.scale)))
    return NominalModel(plant, plant)


def _constant_of(diagonal: bool) -> Any:
    def make(
        f: NominalFamily, root: str, length: float, params: HydroParams, true_plant: Plant, q0: Any
    ) -> NominalModel:
        plant = _uniform(f, root, length, params, true_plant, q0).plant
        M0 = true_plant.clone().augmented_mass_matrix(np.asarray(q0, dtype=float))
        Mbar = f.scale * (np.diag(np.diag(M0)) if diagonal else M0)
        return NominalModel(plant, np.array(Mbar, dtype=float))

    return make


#: The registry of nominal families (entry-point group ``biofish_pin.nominals``).
registry = Registry(
    "nominal family", "biofish_pin.nominals", adapt=lambda n, obj, o: Entry(n, obj, origin=o)
)
_SCALE = (Param("scale", 0.8, "", "the factor s (> 0)", low=0.0, strict=True),)
registry.register(
    name="uniform",
    factory=_uniform,
    doc="every mass, inertia and coefficient x s (the paper: uniform:0.8)",
    params=_SCALE,
)
registry.register(
    name="split",
    factory=_split,
    doc="separate factors on the rigid body, added mass, damping and buoyancy",
    params=tuple(
        Param(k, 1.0, "", f"factor on the {k.replace('_', ' ')}", low=0.0, strict=True)
        for k in SPLIT_PARTS
    ),
    options={"parts": SPLIT_PARTS},
)
registry.register(
    name="constant",
    factory=_constant_of(False),
    doc="Mbar = s M_aug(q0), a constant matrix",
    params=_SCALE,
)
registry.register(
    name="diagonal", factory=_constant_of(True), doc="Mbar = s diag(M_aug(q0))", params=_SCALE
)
registry.register(
    name="rigid_only",
    factory=_rigid_only,
    doc="the nominal knows no water: Mbar = s M_rb(q)",
    params=_SCALE,
)

names, get, register, unregister, build, label = registry.api()


def __getattr__(name: str) -> Any:
    if name == "FAMILIES":  # the family names, built-ins and plug-ins (the registry's)
        return registry.names()
    raise AttributeError(name)


def parse_nominal(text: str | NominalFamily) -> NominalFamily:
    """A family from its text form: ``"uniform:0.8"``, ``"split:rigid=0.8,added_mass=0.5"``,
    ``"constant:0.8"``, ``"diagonal:0.8"``, ``"rigid_only:0.8"``.

    Raises:
        InvalidParameterError: unknown family, missing or bad factor.
    """
    if isinstance(text, NominalFamily):
        return text
    if not isinstance(text, str):
        raise InvalidParameterError("nominal", text, "a family string such as 'uniform:0.8'")
    kind, sep, rest = text.strip().partition(":")
    if kind not in registry:
        raise InvalidParameterError(
            "nominal", text, f"'<family>:<factor>' with family in {registry.names()}"
        )
    if not sep or not rest.strip():
        raise InvalidParameterError("nominal", text, f"a factor after '{kind}:'")
    part_names = registry.get(kind).options.get("parts")
    if not part_names:
        return NominalFamily(kind, _factor(f"nominal {kind} scale", rest.strip()))
    parts: dict[str, float] = {}
    for item in rest.split(","):
        key, eq, value = item.strip().partition("=")
        if not eq:
            raise InvalidParameterError("nominal", text, f"{kind} factors as 'name=value'")
        if key in parts:
            raise InvalidParameterError("nominal", text, f"each {kind} factor once ({key!r} twice)")
        if key not in part_names:
            raise InvalidParameterError("nominal", text, f"{kind} factors among {part_names}")
        parts[key] = _factor(f"nominal {kind} {key}", value)
    return NominalFamily(kind, parts=parts)
