r"""Nominal-model families: what the controller believes the fish to be.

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .exceptions import InvalidParameterError
from .hydro import default_water
from .hydro.params import HydroParams
from .model import load
from .plant import Plant

#: The family names, in the order of the module table.
FAMILIES = ("uniform", "split", "constant", "diagonal", "rigid_only")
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


@dataclass(frozen=True)
class NominalFamily:
    """One nominal model of a family (see the module table); build with :meth:`build`.

    Attributes:
        kind: one of :data:`FAMILIES`.
        scale: the factor ``s`` (``uniform``, ``constant``, ``diagonal``, ``rigid_only``).
        parts: the ``split`` factors, a dict over :data:`SPLIT_PARTS`.
    """

    kind: str = "uniform"
    scale: float = 0.8
    parts: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind not in FAMILIES:
            raise InvalidParameterError("nominal", self.kind, f"a family in {FAMILIES}")
        if self.kind == "split":
            unknown = sorted(set(self.parts) - set(SPLIT_PARTS))
            if unknown:
                raise InvalidParameterError(
                    "nominal", f"split:{unknown[0]}=…", f"split factors among {SPLIT_PARTS}"
                )
            full = {k: _factor(f"nominal split {k}", self.parts.get(k, 1.0)) for k in SPLIT_PARTS}
            object.__setattr__(self, "parts", full)
            object.__setattr__(self, "scale", math.nan)
        else:
            if self.parts:
                raise InvalidParameterError("nominal", self.parts, f"no factors for {self.kind}")
            object.__setattr__(self, "scale", _factor(f"nominal {self.kind} scale", self.scale))

    def __str__(self) -> str:
        if self.kind == "split":
            return "split:" + ",".join(f"{k}={self.parts[k]:g}" for k in SPLIT_PARTS)
        return f"{self.kind}:{self.scale:g}"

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
            root: ``"euler"`` or ``"freeflyer"`` (:func:`biofish_pin.model.load`).
            length: vehicle length [m].
            params: the true hydrodynamic parameters of that vehicle.
            true_plant: the true plant (for ``constant``/``diagonal``: M_aug(q0)).
            q0: the initial configuration [m, rad] (``constant``/``diagonal``).
        """
        if self.kind == "split":
            p = self.parts
            water = default_water(
                params.scaled_parts(
                    added_mass=p["added_mass"], damping=p["damping"], restoring=p["restoring"]
                )
            )
            plant = Plant(load(root, p["rigid"], length=length), water)
            return NominalModel(plant, plant)
        s = self.scale
        if self.kind == "rigid_only":
            plant = Plant(load(root, s, length=length))
            return NominalModel(plant, plant)
        plant = Plant(load(root, s, length=length), default_water(params.scaled(s)))
        if self.kind == "uniform":
            return NominalModel(plant, plant)
        M0 = true_plant.create_data().mass_matrix(np.asarray(q0, dtype=float))
        Mbar = s * (M0 if self.kind == "constant" else np.diag(np.diag(M0)))
        return NominalModel(plant, np.array(Mbar, dtype=float))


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
    if kind not in FAMILIES:
        raise InvalidParameterError(
            "nominal", text, f"'<family>:<factor>' with family in {FAMILIES}"
        )
    if not sep or not rest.strip():
        raise InvalidParameterError("nominal", text, f"a factor after '{kind}:'")
    if kind != "split":
        return NominalFamily(kind, _factor(f"nominal {kind} scale", rest.strip()))
    parts: dict[str, float] = {}
    for item in rest.split(","):
        key, eq, value = item.strip().partition("=")
        if not eq:
            raise InvalidParameterError("nominal", text, "split factors as 'name=value'")
        if key in parts:
            raise InvalidParameterError("nominal", text, f"each split factor once ({key!r} twice)")
        if key not in SPLIT_PARTS:
            raise InvalidParameterError("nominal", text, f"split factors among {SPLIT_PARTS}")
        parts[key] = _factor(f"nominal split {key}", value)
    return NominalFamily("split", parts=parts)
