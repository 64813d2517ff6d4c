"""Vehicles: a registry of descriptions, and any user's description from its files.

A vehicle is a robot description plus its water (:class:`Vehicle`): ``bf.vehicles.names()``,
``get(name)``, ``register(...)``, ``build(name, root=..., length=...)``, and
:func:`from_file` for a description of one's own (URDF + a sidecar keyed by the URDF's own
link names, ``<stem>_hydro.toml`` by default). Third-party packages add vehicles through the
entry-point group ``biofish_pin.vehicles`` (an :class:`~biofish_pin.registry.Entry` whose
factory takes ``root=``, ``length=`` and ``base=`` and returns a :class:`Vehicle`).

Built-ins:

* ``fish``: the 0.5 m carangiform fish (head, two tail joints), ``urdf/biofish.urdf``;
* ``paper_scale`` (``paper-scale``): the same fish scaled geometrically to 1.6 m, the
  reproduction's vehicle;
* ``fish3``: a 0.5 m fish with three tail joints (the fish's peduncle in two segments),
  ``urdf/fish3.urdf``;
* ``bluerov2_heavy``: the BlueROV2 Heavy, 8 T200 thrusters (von Benzon et al. 2022);
* ``bluerov2``: the BlueROV2, 6 T200 thrusters (Wu 2018);
* ``remus100``: the REMUS 100 torpedo AUV, rudder, stern planes and propeller (Fossen 2021,
  the Python Vehicle Simulator), with ``variant="pvs"`` for PVS's modelling choices
  (:mod:`.variants`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, cast

from ..exceptions import InvalidParameterError
from ..hydro.lift_drag import LiftDragSurface
from ..hydro.params import HYDRO_PATH
from ..model import URDF_DIR
from ..registry import Entry, Param, Registry
from .actuation import FlowActuator, JointMotor, Thruster
from .fish import URDF_PATH
from .variants import VARIANTS, with_variant
from .vehicle import Vehicle, check_sidecar, default_sidecar, from_description

#: The fish's sources, in one sentence (docs/physics.md has every number).
FISH_SOURCE = (
    "ours: a 0.5 m carangiform fish from published recipes (Fossen-form hydrodynamics, "
    "Lighthill tail thrust), docs/physics.md"
)

#: The options every vehicle factory takes (``root``, ``length`` [m], ``base``): give them
#: as the ``params`` of a vehicle's :class:`~biofish_pin.registry.Entry`.
OPTIONS = (
    Param("root", "freeflyer", "", "the floating base: freeflyer or euler", kind="str"),
    Param("length", None, "m", "geometric scaling to this body length", low=0.0, strict=True),
    Param("base", None, "", "the link the floating base carries (default: the root link)",
          kind="str"),
)  # fmt: skip


def _adapt(name: str, obj: Any, origin: str) -> Entry:
    return Entry(name, obj, params=OPTIONS, cls=Vehicle, origin=origin)


registry = Registry("vehicle", "biofish_pin.vehicles", base=Vehicle, adapt=_adapt)
names, get, register, unregister, _build, label = registry.api()


def _files(
    urdf: Path, hydro: Path, default_length: float | None, name: str, source: str
) -> Callable[..., Vehicle]:
    """The factory of a vehicle made of a URDF and its sidecar."""

    def make(
        root: str = "freeflyer", length: float | None = None, base: str | None = None
    ) -> Vehicle:
        return from_description(
            urdf,
            hydro,
            root=root,
            base=base,
            length=length if length is not None else default_length,
            name=name,
            source=source,
        )

    return make


register(
    Entry(
        "fish",
        _files(URDF_PATH, HYDRO_PATH, None, "fish", FISH_SOURCE),
        label="fish (0.5 m)",
        params=OPTIONS,
        cls=Vehicle,
        doc="the 0.5 m carangiform fish: head and two tail joints",
    )
)
register(
    Entry(
        "paper_scale",
        _files(URDF_PATH, HYDRO_PATH, 1.6, "paper-scale", FISH_SOURCE + ", scaled to 1.6 m"),
        label="paper-scale (1.6 m)",
        params=OPTIONS,
        cls=Vehicle,
        doc="the fish scaled geometrically to 1.6 m (Froude similarity)",
    )
)
register(
    Entry(
        "fish3",
        _files(
            URDF_DIR / "fish3.urdf",
            URDF_DIR / "fish3_hydro.toml",
            None,
            "fish3",
            FISH_SOURCE + "; the peduncle split into two equal segments",
        ),
        label="fish3 (0.5 m)",
        params=OPTIONS,
        cls=Vehicle,
        doc="a 0.5 m fish with three tail joints",
    )
)


#: BlueROV2 Heavy's and BlueROV2's sources, in one sentence each (docs/vehicles.md has every
#: number).
BLUEROV2_HEAVY_SOURCE = (
    "von Benzon et al. (2022), J. Mar. Sci. Eng. 10:1898, Table 1 (rigid body, added mass, "
    "damping); Wu (2018), Flinders University, Table 4.2 (thrusters); Blue Robotics' T200 16 V data"
)
BLUEROV2_SOURCE = (
    "Wu (2018), Flinders University, Tables 5.1-5.3 (rigid body, added mass, damping) and 4.2 "
    "(thrusters); Blue Robotics' T200 16 V data"
)
for _name, _doc, _source in (
    ("bluerov2_heavy", "BlueROV2 Heavy: 8 T200 thrusters, fully actuated", BLUEROV2_HEAVY_SOURCE),
    ("bluerov2", "BlueROV2: 6 T200 thrusters, pitch not actuated", BLUEROV2_SOURCE),
):
    register(
        Entry(
            _name,
            _files(
                URDF_DIR / f"{_name}.urdf", URDF_DIR / f"{_name}_hydro.toml", None, _name, _source
            ),
            label=_name.replace("_", " ").replace("bluerov2", "BlueROV2").replace("heavy", "Heavy"),
            params=OPTIONS,
            cls=Vehicle,
            doc=_doc,
        )
    )


#: REMUS 100's sources, in one sentence (docs/vehicles.md has every number).
REMUS100_SOURCE = (
    "Fossen (2021), Handbook of Marine Craft Hydrodynamics and Motion Control, 2nd ed., §8.4.2, "
    "and the Python Vehicle Simulator's remus100.py; Allen et al. (2000), OCEANS 2000 (drag)"
)


def _remus100(
    root: str = "freeflyer",
    length: float | None = None,
    base: str | None = None,
    variant: str = "textbook",
) -> Vehicle:
    """REMUS 100, in the textbook form or with PVS's choices (``variant="pvs"``)."""
    make = _files(
        URDF_DIR / "remus100.urdf", URDF_DIR / "remus100_hydro.toml", None, "remus100",
        REMUS100_SOURCE,
    )  # fmt: skip
    return with_variant(make(root=root, length=length, base=base), variant)


register(
    Entry(
        "remus100",
        _remus100,
        label="REMUS 100",
        params=(
            *OPTIONS,
            Param(
                "variant", "textbook", "", f"the modelling variant, one of {VARIANTS}", kind="str"
            ),
        ),
        cls=Vehicle,
        doc="REMUS 100 torpedo AUV: rudder, stern planes, propeller (3 inputs, 6 DOF)",
    )
)


def build(name: str, **options: Any) -> Vehicle:
    """The registered vehicle ``name`` with its options (``root=``, ``length=`` [m],
    ``base=``: the link the floating base carries).

    Raises:
        InvalidParameterError: an unknown name or option.
        PluginError: a plug-in vehicle that failed.
    """
    return cast(Vehicle, _build(name, **options))  # the registry checked the type


def from_file(path: str | Path, hydro: str | Path | None = None, **options: Any) -> Vehicle:
    """A vehicle from a description file of one's own: a URDF with its sidecar, or an SDF
    (gz-sim) model with its Hydrodynamics, Thruster and LiftDrag systems
    (:mod:`biofish_pin.vehicles.sdf`).

    Args:
        path: the description (``.urdf`` or ``.sdf``).
        hydro: the URDF's sidecar (default ``<stem>_hydro.toml`` beside it).
        options: ``root=`` (``"freeflyer"``/``"euler"``), ``base=`` (the link the floating
            base carries; default the description's root link), ``length=`` [m] (URDF),
            ``name=``, ``source=``, ``fluid_density=`` [kg/m³] (SDF: the world's).
    """
    known = {"root", "base", "length", "name", "source", "fluid_density"}
    unknown = sorted(set(options) - known)
    if unknown:
        raise InvalidParameterError("option", unknown, f"some of {sorted(known)}")
    return from_description(path, hydro, **options)


#: The suffixes of the description files :func:`from_file` reads.
DESCRIPTION_SUFFIXES = (".urdf", ".sdf")


def is_description(vehicle: object) -> bool:
    """True when ``vehicle`` names a description file (a path, or text ending in
    ``.urdf``/``.sdf``) rather than a registered vehicle."""
    return isinstance(vehicle, Path) or (
        isinstance(vehicle, str) and vehicle.lower().endswith(DESCRIPTION_SUFFIXES)
    )


def resolve(vehicle: str | Path | Vehicle, **options: Any) -> Vehicle:
    """A :class:`Vehicle` from a registered name, a description's path or a vehicle."""
    if isinstance(vehicle, Vehicle):
        return vehicle
    if is_description(vehicle):
        return from_file(vehicle, **options)
    return build(str(vehicle), **options)


def catalogue() -> list[dict[str, Any]]:
    """One row per registered vehicle (built at its defaults): name, label, mass and
    displaced mass [kg], length [m], nq, nv, the base's and the joints' DOF, its actuators,
    wetted and dry links, and its source. A plug-in that fails is a row with its error."""
    rows: list[dict[str, Any]] = []
    for entry in registry:
        try:
            v = build(entry.name)
        except Exception as err:  # one broken plug-in must not hide the others
            rows.append({"name": entry.name, "label": entry.label, "error": str(err)})
            continue
        rows.append(
            {
                "name": entry.name,
                "label": entry.label,
                "mass_kg": v.mass,
                "displaced_mass_kg": v.displaced_mass,
                "length_m": v.length,
                "nq": v.model.nq,
                "nv": v.model.nv,
                "base_dof": v.base_dof,
                "joint_dof": v.model.nv - v.base_dof,
                "actuators": [m.joint for m in v.actuators],
                "links": list(v.params.link_names),
                "dry_links": list(v.params.dry),
                "base_frame": v.base_frame,
                "source": v.source,
                "origin": entry.origin,
            }
        )
    return rows


__all__ = [
    "BLUEROV2_HEAVY_SOURCE",
    "BLUEROV2_SOURCE",
    "FISH_SOURCE",
    "OPTIONS",
    "REMUS100_SOURCE",
    "VARIANTS",
    "FlowActuator",
    "JointMotor",
    "LiftDragSurface",
    "Thruster",
    "Vehicle",
    "build",
    "catalogue",
    "check_sidecar",
    "default_sidecar",
    "from_file",
    "get",
    "is_description",
    "label",
    "names",
    "register",
    "registry",
    "resolve",
    "unregister",
    "with_variant",
]
