"""Hydrodynamic parameter sets (frozen dataclasses with units) and their loader.

The numbers live in ``urdf/biofish_hydro.toml`` beside the URDF; this module
reads them, validates them and scales them:

* :func:`load_hydro_params` with ``length=`` gives the geometrically (Froude)
  scaled vehicle (:mod:`biofish_pin.scaling`);
* every parameter class has ``scaled(s)``, which multiplies every coefficient
  (volumes, added masses, damping, fin virtual mass) by ``s`` and leaves the
  geometry alone: ``scaled(0.8)`` is the paper's nominal model.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from .. import scaling
from .._validation import check_positive, real_array
from ..exceptions import DimensionError, InvalidParameterError, ModelLoadError
from ..fileio import read_text_file
from ..model import URDF_DIR

#: Default sidecar file.
HYDRO_PATH = URDF_DIR / "biofish_hydro.toml"

#: Largest sidecar read [bytes] (a sidecar is a few tables per link).
MAX_SIDECAR_BYTES = 4 << 20

_TRANSLATION = slice(0, 3)
_ROTATION = slice(3, 6)


def _vec(name: str, value: ArrayLike, size: int) -> np.ndarray:
    x = real_array(name, value)
    if x.shape != (size,):
        raise DimensionError(name, x.shape, (size,))
    if not np.all(np.isfinite(x)):
        raise InvalidParameterError(name, value, "finite entries")
    x.setflags(write=False)
    return x


def check_added_mass(name: str, value: ArrayLike) -> np.ndarray:
    """Return a read-only 6×6 added-mass matrix after checking it is symmetric PSD.

    Accepts a 6-vector (the diagonal) or a 6×6 matrix [kg, kg·m, kg·m²].

    Raises:
        DimensionError: not 6 or 6×6.
        InvalidParameterError: non-finite, not symmetric, or indefinite.
    """
    a = real_array(name, value)
    if a.shape == (6,):
        a = np.diag(a)
    if a.shape != (6, 6):
        raise DimensionError(name, a.shape, (6, 6))
    if not np.all(np.isfinite(a)):
        raise InvalidParameterError(name, value, "finite entries")
    scale = max(1.0, float(np.abs(a).max()))
    if not np.allclose(a, a.T, rtol=0.0, atol=1e-12 * scale):
        raise InvalidParameterError(name, a.tolist(), "a symmetric matrix")
    eig = np.linalg.eigvalsh(a)
    if eig.min() < -1e-12 * scale:
        raise InvalidParameterError(
            name, a.tolist(), f"a positive semidefinite matrix (min eigenvalue {eig.min():.3g})"
        )
    a = 0.5 * (a + a.T)
    a.setflags(write=False)
    return a


def _matrix(name: str, value: object) -> np.ndarray:
    """A finite 6×6 matrix, or a typed error naming it."""
    a = real_array(name, value)
    if a.shape != (6, 6):
        raise DimensionError(name, a.shape, (6, 6))
    if not np.all(np.isfinite(a)):
        raise InvalidParameterError(name, a.tolist(), "finite entries")
    return np.array(a, dtype=float)


def _froude(k: float, kind: str) -> np.ndarray:
    """Froude factors of the entries of a 6×6 map onto a wrench: a force scales as k³, a
    moment as k⁴, a velocity as k^½ and an angular rate as k^-½, so the entry ``(i, j)``
    scales as wrench ``i`` over what it multiplies: ``ν_j`` (``kind="linear"``),
    ``|ν_j| ν_j`` (``"quadratic"``) or ``|u| ν_j`` with ``u`` the surge speed (``"speed"``)."""
    force = np.array([3.0, 3.0, 3.0, 4.0, 4.0, 4.0])[:, None]
    velocity = np.array([0.5, 0.5, 0.5, -0.5, -0.5, -0.5])[None, :]
    extra = {"linear": 0.0, "quadratic": velocity, "speed": 0.5}[kind]
    return np.power(float(k), force - velocity - extra)


@dataclass(frozen=True)
class LinkHydroParams:
    """Hydrodynamic coefficients of one link, in its hydrodynamic centre frame.

    The centre frame is the link frame translated to ``center`` (the centre of
    buoyancy), with the link's axes.

    Attributes:
        name: link name in the URDF.
        volume: displaced volume [m³].
        center: centre of buoyancy in the link frame [m], shape ``(3,)``.
        added_mass: 6×6 symmetric PSD added-mass matrix [kg, kg·m, kg·m²].
        linear_damping: diagonal linear damping, ``(3,)`` [N·s/m] then ``(3,)`` [N·m·s]
            (a full 6×6 given here is split: its diagonal stays here, the rest goes to
            ``linear_coupling``).
        quadratic_damping: diagonal quadratic damping, ``(3,)`` [kg/m] then ``(3,)`` [kg·m²]
            (a full 6×6 is split the same way into ``quadratic_coupling``).
        linear_coupling: the off-diagonal linear damping :math:`X_l` (zero diagonal):
            :math:`f \\mathrel{-}= X_l \\nu_r` (gz's ``xV``, ``nV``...).
        quadratic_coupling: the off-diagonal quadratic damping :math:`X_q` (zero diagonal):
            :math:`f \\mathrel{-}= X_q (|\\nu_r| \\circ \\nu_r)` (Fossen's :math:`N_{v|v|}`, gz's
            ``nVabsV``...).
        speed_damping: forward-speed linear damping :math:`D_u` (6×6; a 6-vector is its
            diagonal): :math:`f \\mathrel{-}= |u_r| D_u \\nu_r`, ``u_r`` the surge of ``ν_r``.
        linear_damping_decay: :math:`c` ``(6,)`` [s/m]: the linear damping fades with the speed
            through the water, :math:`D_{l,i}\\,e^{-c_i U_r}` with :math:`U_r = |\\nu_{r,1:3}|`
            (Fossen's REMUS 100, where quadratic drag and lift take over at speed); default 0.
    """

    name: str
    volume: float
    center: np.ndarray
    added_mass: np.ndarray
    linear_damping: np.ndarray
    quadratic_damping: np.ndarray
    linear_coupling: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((6, 6)))
    quadratic_coupling: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((6, 6)))
    speed_damping: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((6, 6)))
    linear_damping_decay: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(6))

    def __post_init__(self) -> None:
        decay = _vec(f"{self.name}.linear_damping_decay", self.linear_damping_decay, 6)
        if np.any(decay < 0):
            raise InvalidParameterError(
                f"{self.name}.linear_damping_decay", decay.tolist(), "entries >= 0 [s/m]"
            )
        object.__setattr__(self, "linear_damping_decay", decay)
        object.__setattr__(
            self, "volume", check_positive(f"{self.name}.volume", self.volume, allow_zero=True)
        )
        object.__setattr__(self, "center", _vec(f"{self.name}.center", self.center, 3))
        object.__setattr__(
            self, "added_mass", check_added_mass(f"{self.name}.added_mass", self.added_mass)
        )
        for field, coupling in (
            ("linear_damping", "linear_coupling"),
            ("quadratic_damping", "quadratic_coupling"),
        ):
            value = getattr(self, field)
            full = real_array(f"{self.name}.{field}", value)
            if full.shape == (6, 6):  # a full matrix: the diagonal here, the rest coupling
                given = _matrix(f"{self.name}.{coupling}", getattr(self, coupling))
                if given.any():
                    raise InvalidParameterError(
                        f"{self.name}.{coupling}", given.tolist(), f"zero with a 6×6 {field}"
                    )
                object.__setattr__(self, coupling, full - np.diag(np.diag(full)))
                value = np.diag(full).copy()
            x = _vec(f"{self.name}.{field}", value, 6)
            if np.any(x < 0):
                raise InvalidParameterError(f"{self.name}.{field}", x.tolist(), "entries >= 0")
            object.__setattr__(self, field, x)
            c = _matrix(f"{self.name}.{coupling}", getattr(self, coupling))
            if np.diag(c).any():
                raise InvalidParameterError(
                    f"{self.name}.{coupling}", c.tolist(), f"a zero diagonal (it is {field})"
                )
            c.setflags(write=False)
            object.__setattr__(self, coupling, c)
        du = real_array(f"{self.name}.speed_damping", self.speed_damping)
        du = np.diag(_vec(f"{self.name}.speed_damping", du, 6)) if du.ndim == 1 else du
        du = _matrix(f"{self.name}.speed_damping", du)
        du.setflags(write=False)
        object.__setattr__(self, "speed_damping", du)

    @property
    def coupled(self) -> bool:
        """True when the link has off-diagonal or forward-speed damping."""
        return bool(
            self.linear_coupling.any() or self.quadratic_coupling.any() or self.speed_damping.any()
        )

    def scaled(self, s: float) -> LinkHydroParams:
        """Every coefficient times ``s`` (geometry unchanged): the nominal variant."""
        s = check_positive("s", s)
        return self.scaled_parts(added_mass=s, damping=s, restoring=s)

    def scaled_parts(
        self, *, added_mass: float = 1.0, damping: float = 1.0, restoring: float = 1.0
    ) -> LinkHydroParams:
        """Added mass, damping (linear and quadratic) and volume times their own factors."""
        ka = check_positive("added_mass", added_mass)
        kd = check_positive("damping", damping)
        kr = check_positive("restoring", restoring)
        return dataclasses.replace(
            self,
            volume=kr * self.volume,
            added_mass=ka * self.added_mass,
            linear_damping=kd * self.linear_damping,
            quadratic_damping=kd * self.quadratic_damping,
            linear_coupling=kd * self.linear_coupling,
            quadratic_coupling=kd * self.quadratic_coupling,
            speed_damping=kd * self.speed_damping,
        )

    def resized(self, k: float) -> LinkHydroParams:
        """Geometrically scaled by length ratio ``k`` (Froude powers, :mod:`biofish_pin.scaling`)."""
        f = scaling.factor
        ma = np.array(self.added_mass)
        ma[_TRANSLATION, _TRANSLATION] *= f("mass", k)
        ma[_ROTATION, _ROTATION] *= f("inertia", k)
        ma[_TRANSLATION, _ROTATION] *= f("coupling", k)
        ma[_ROTATION, _TRANSLATION] *= f("coupling", k)
        dl = np.concatenate(
            [
                self.linear_damping[:3] * f("linear_damping_translation", k),
                self.linear_damping[3:] * f("linear_damping_rotation", k),
            ]
        )
        dq = np.concatenate(
            [
                self.quadratic_damping[:3] * f("quadratic_damping_translation", k),
                self.quadratic_damping[3:] * f("quadratic_damping_rotation", k),
            ]
        )
        return dataclasses.replace(
            self,
            volume=self.volume * k**3,
            center=k * self.center,
            added_mass=ma,
            linear_damping=dl,
            quadratic_damping=dq,
            linear_coupling=self.linear_coupling * _froude(k, "linear"),
            quadratic_coupling=self.quadratic_coupling * _froude(k, "quadratic"),
            speed_damping=self.speed_damping * _froude(k, "speed"),
            linear_damping_decay=self.linear_damping_decay / np.sqrt(k),  # c U is a pure number
        )


@dataclass(frozen=True)
class FinParams:
    """Parameters of a tail fin in Lighthill's elongated-body theory.

    Attributes:
        frame: name of the model frame at the fin's trailing edge (the sidecar's
            ``[fin] frame``; the description names it).
        span: fin span (depth) at the trailing edge ``s`` [m].
        chord: fin chord ``L_f`` [m].
        beta: Lighthill's correction factor [-].
        mass_factor: extra factor on the virtual mass (1 for the true plant,
            0.8 for the nominal one) [-].
    """

    frame: str
    span: float = 0.12
    chord: float = 0.05
    beta: float = 1.0
    mass_factor: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.frame, str) or not self.frame:
            raise InvalidParameterError("fin.frame", self.frame, "the name of a model frame")
        for field in ("span", "chord", "beta"):
            object.__setattr__(self, field, check_positive(f"fin.{field}", getattr(self, field)))
        object.__setattr__(
            self,
            "mass_factor",
            check_positive("fin.mass_factor", self.mass_factor, allow_zero=True),
        )

    def virtual_mass(self, density: float) -> float:
        r"""Virtual mass per unit length :math:`m = \frac{\pi}{4}\rho s^2 \beta` [kg/m]."""
        return self.mass_factor * 0.25 * np.pi * density * self.span**2 * self.beta

    def scaled(self, s: float) -> FinParams:
        """Virtual mass times ``s`` (geometry unchanged)."""
        return dataclasses.replace(self, mass_factor=check_positive("s", s) * self.mass_factor)

    def resized(self, k: float) -> FinParams:
        """Geometrically scaled by length ratio ``k``."""
        return dataclasses.replace(self, span=k * self.span, chord=k * self.chord)


#: How the cross-flow drag integral over the hull is summed: exactly, or as PVS's 21 strips.
CROSSFLOW_SUMS = ("exact", "pvs")


@dataclass(frozen=True)
class HullParams:
    """A slender hull's lift, drag and cross-flow drag (:mod:`biofish_pin.hydro.hull`).

    Attributes:
        link: the hull's link (its forces act at that link's centre frame).
        length: hull length :math:`L` [m].
        diameter: hull diameter :math:`d` [m] (the lift formula's span, the cross-flow's
            beam and draft).
        area: the lift and drag reference area :math:`S` [m²].
        parasitic_drag: :math:`C_{D0}` at zero angle of attack [-] (on :math:`S`).
        oswald: Oswald's efficiency :math:`e` [-].
        crossflow_drag: the 2-D cross-flow drag coefficient :math:`C_{D,2D}` [-] (Hoerner's
            curve at the section's beam over twice its draft).
        crossflow_sum: ``"exact"`` (the integral along the hull) or ``"pvs"`` (PVS's sum:
            21 stations from :math:`-L/2` to :math:`L/2`, each :math:`L/20` wide).
        factor: a factor on every coefficient (the nominal model's ``scaled``) [-].
    """

    link: str
    length: float
    diameter: float
    area: float
    parasitic_drag: float
    crossflow_drag: float
    oswald: float = 0.7
    crossflow_sum: str = "exact"
    factor: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.link, str) or not self.link:
            raise InvalidParameterError("hull.link", self.link, "the name of a link")
        for field in ("length", "diameter", "area", "oswald", "factor"):
            object.__setattr__(self, field, check_positive(f"hull.{field}", getattr(self, field)))
        for field in ("parasitic_drag", "crossflow_drag"):
            value = check_positive(f"hull.{field}", getattr(self, field), allow_zero=True)
            object.__setattr__(self, field, value)
        if self.crossflow_sum not in CROSSFLOW_SUMS:
            raise InvalidParameterError(
                "hull.crossflow_sum", self.crossflow_sum, f"one of {CROSSFLOW_SUMS}"
            )

    def scaled(self, s: float) -> HullParams:
        """Every coefficient times ``s`` (geometry unchanged)."""
        return dataclasses.replace(self, factor=check_positive("s", s) * self.factor)

    def resized(self, k: float) -> HullParams:
        """Geometrically scaled by length ratio ``k``."""
        return dataclasses.replace(
            self, length=k * self.length, diameter=k * self.diameter, area=k * k * self.area
        )


@dataclass(frozen=True)
class GaitParams:
    """Carangiform tail-beat gait (Lighthill body wave).

    Attributes:
        frequency: tail-beat frequency ``f`` [Hz].
        tip_amplitude: lateral amplitude of the trailing edge (half peak-to-peak) [m].
        wavelength: body wavelength λ [m].
    """

    frequency: float = 1.5
    tip_amplitude: float = 0.05
    wavelength: float = 0.5

    def __post_init__(self) -> None:
        for field in ("frequency", "tip_amplitude", "wavelength"):
            object.__setattr__(self, field, check_positive(f"gait.{field}", getattr(self, field)))

    def resized(self, k: float) -> GaitParams:
        """Geometrically scaled by ``k``: lengths ×k, frequency ×k^(-1/2) (Froude)."""
        return GaitParams(
            frequency=self.frequency * scaling.factor("frequency", k),
            tip_amplitude=k * self.tip_amplitude,
            wavelength=k * self.wavelength,
        )


@dataclass(frozen=True)
class HydroParams:
    """Everything the water needs to know about one vehicle.

    Attributes:
        density: water density ρ [kg/m³].
        links: per-link coefficients, one per wetted link of the description, each named by
            the description's own link name (:attr:`LinkHydroParams.name`), in the sidecar's
            order.
        fin: the tail fin's (Lighthill) parameters; None for a vehicle without one.
        hull: a slender hull's lift, drag and cross-flow drag; None for a vehicle without.
        gait: default tail-beat gait; None for a vehicle that does not swim with its tail.
        length: reference length of the vehicle these numbers describe [m] (the length a
            geometric scaling ``length=`` is measured against).
        dry: links of the description declared dry (they have mass but no water).
        added_mass_coriolis: the added mass's Coriolis and centripetal wrench
            :math:`\\nu_r \\times^* M_A \\nu_r` is on (gz-sim's ``disable_coriolis`` turns it off).
        munk_moment: False leaves out the terms of :math:`C_A(\\nu_r)` that Fossen's Python
            Vehicle Simulator sets to zero for its REMUS 100 (the Munk moment in yaw and the
            quadratic pitching terms: entries (4,0), (0,4), (4,2), (2,4), (5,0), (0,5), (5,1),
            (1,5) of :math:`C_A` in Fossen's ``m2c`` form); True (the textbook form) keeps them.
    """

    density: float
    links: tuple[LinkHydroParams, ...]
    fin: FinParams | None = None
    gait: GaitParams | None = None
    length: float = scaling.REFERENCE_LENGTH
    dry: tuple[str, ...] = ()
    added_mass_coriolis: bool = True
    munk_moment: bool = True
    hull: HullParams | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "density", check_positive("density", self.density))
        object.__setattr__(self, "length", check_positive("length", self.length))
        for flag in ("added_mass_coriolis", "munk_moment"):
            if not isinstance(getattr(self, flag), bool):
                raise InvalidParameterError(flag, getattr(self, flag), "true or false")
        names = [p.name for p in self.links]
        twice = sorted({n for n in names if names.count(n) > 1} | (set(names) & set(self.dry)))
        if twice:
            raise InvalidParameterError("links", twice, "each link named once (wet or dry)")

    @property
    def link_names(self) -> tuple[str, ...]:
        """The wetted links' names, in :attr:`links` order."""
        return tuple(p.name for p in self.links)

    def link(self, name: str) -> LinkHydroParams:
        """The coefficients of the link called ``name``."""
        for p in self.links:
            if p.name == name:
                return p
        raise InvalidParameterError("link", name, f"one of {list(self.link_names)}")

    def require_fin(self) -> FinParams:
        """The tail fin, or a typed error for a vehicle that has none."""
        if self.fin is None:
            raise InvalidParameterError(
                "fin", None, "a vehicle with a [fin] table (a fish-like vehicle)"
            )
        return self.fin

    def require_gait(self) -> GaitParams:
        """The tail-beat gait, or a typed error for a vehicle that has none."""
        if self.gait is None:
            raise InvalidParameterError(
                "gait", None, "a vehicle with a [gait] table (a fish-like vehicle)"
            )
        return self.gait

    def scaled(self, s: float) -> HydroParams:
        """Every hydrodynamic coefficient times ``s`` (the nominal model for ``s = 0.8``)."""
        fin = None if self.fin is None else self.fin.scaled(s)
        hull = None if self.hull is None else self.hull.scaled(s)
        links = tuple(p.scaled(s) for p in self.links)
        return dataclasses.replace(self, links=links, fin=fin, hull=hull)

    def scaled_parts(
        self, *, added_mass: float = 1.0, damping: float = 1.0, restoring: float = 1.0
    ) -> HydroParams:
        """Separate factors: added mass (the fin's virtual mass too), damping, buoyancy."""
        links = tuple(
            p.scaled_parts(added_mass=added_mass, damping=damping, restoring=restoring)
            for p in self.links
        )
        fin = None if self.fin is None else self.fin.scaled(added_mass)
        hull = None if self.hull is None else self.hull.scaled(damping)
        return dataclasses.replace(self, links=links, fin=fin, hull=hull)

    def resized(self, k: float) -> HydroParams:
        """Geometrically scaled by length ratio ``k`` (Froude powers): the vehicle of length
        ``k * self.length``."""
        k = check_positive("k", k)
        if k == 1.0:
            return self
        return dataclasses.replace(
            self,
            links=tuple(p.resized(k) for p in self.links),
            fin=None if self.fin is None else self.fin.resized(k),
            hull=None if self.hull is None else self.hull.resized(k),
            gait=None if self.gait is None else self.gait.resized(k),
            length=k * self.length,
        )


#: The keys of one ``[links.<name>]`` table of a sidecar (``dry = true`` stands alone).
LINK_KEYS = ("volume", "center", "added_mass", "linear_damping", "quadratic_damping")
#: The optional keys of a ``[links.<name>]`` table (off-diagonal and forward-speed damping).
LINK_OPTIONAL_KEYS = (
    "linear_coupling", "quadratic_coupling", "speed_damping", "linear_damping_decay",
)  # fmt: skip
#: The top-level tables of a sidecar (``[[thrusters]]``, ``[[fins]]`` and ``[[propellers]]``
#: are read by the vehicle layer:
#: :func:`biofish_pin.vehicles.vehicle.sidecar_thrusters`).
SIDECAR_TABLES = (
    "vehicle", "water", "links", "fin", "gait", "hull", "thrusters", "fins", "propellers",
)  # fmt: skip
#: The keys of the ``[water]`` table.
WATER_KEYS = ("density", "added_mass_coriolis", "munk_moment")


def _link_table(path: Path, name: str, table: object) -> LinkHydroParams | None:
    """One ``[links.<name>]`` table: the link's coefficients, or None for ``dry = true``."""
    if not isinstance(table, dict):
        raise ModelLoadError(path, f"[links.{name}] is not a table")
    if "dry" in table:
        if table["dry"] is not True or len(table) != 1:
            raise ModelLoadError(
                path, f"[links.{name}]: dry must be true and alone (a dry link has no water)"
            )
        return None
    unknown = sorted(set(table) - set(LINK_KEYS) - set(LINK_OPTIONAL_KEYS))
    missing = [k for k in LINK_KEYS if k not in table]
    if unknown or missing:
        raise ModelLoadError(
            path,
            f"[links.{name}]: "
            + "; ".join(
                ([f"unknown keys {unknown}"] if unknown else [])
                + ([f"missing keys {missing}"] if missing else [])
            )
            + f" (expected {list(LINK_KEYS)}, optionally {list(LINK_OPTIONAL_KEYS)}, or dry = true)",
        )
    return LinkHydroParams(name=name, **table)


def _table(path: Path, raw: dict, key: str, cls: type) -> object:
    value = raw.get(key)
    if value is None:
        return None
    if not isinstance(value, dict):
        raise ModelLoadError(path, f"[{key}] is not a table")
    return cls(**value)


def load_hydro_params(length: float | None = None, path: str | Path | None = None) -> HydroParams:
    """Read a hydrodynamic sidecar, optionally scaled to a vehicle of ``length`` [m].

    The sidecar (TOML) has ``[water] density``, an optional ``[vehicle] length`` (the
    reference length [m] of the description; 0.5 m when absent), one
    ``[links.<name>]`` table per link of the description, keyed by the description's own
    link names (the coefficients :data:`LINK_KEYS`, or ``dry = true``), and, for a fish-like vehicle,
    ``[fin]`` and ``[gait]``. Which links a description needs is checked against the
    description itself (:func:`biofish_pin.vehicles.check_sidecar`).

    Args:
        length: body length of the geometrically scaled vehicle [m] (None: as described).
        path: the sidecar (default: the built-in fish's, ``urdf/biofish_hydro.toml``).

    Raises:
        ModelLoadError: the file is missing or malformed.
        InvalidParameterError, DimensionError: a value is out of range or of the wrong shape.
    """
    path = Path(path) if path is not None else HYDRO_PATH
    try:
        raw = tomllib.loads(read_text_file(path, MAX_SIDECAR_BYTES))
    except OSError as err:
        raise ModelLoadError(path, f"file not readable ({err.strerror})") from err
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ModelLoadError(path, f"malformed TOML ({err})") from err
    if not isinstance(raw.get("links"), dict) or not isinstance(raw.get("water"), dict):
        raise ModelLoadError(path, "expected [water] and [links.<name>] tables")
    unknown_tables = sorted(set(raw) - set(SIDECAR_TABLES))
    if unknown_tables:  # a typo ([thruster]) is never silently ignored
        raise ModelLoadError(
            path, f"unknown tables {unknown_tables} (a sidecar has {list(SIDECAR_TABLES)})"
        )
    unknown = sorted(set(raw["water"]) - set(WATER_KEYS))
    if unknown:
        raise ModelLoadError(path, f"[water]: unknown keys {unknown} (expected {list(WATER_KEYS)})")
    vehicle = raw.get("vehicle", {})
    if not isinstance(vehicle, dict):
        raise ModelLoadError(path, "[vehicle] is not a table")
    try:
        tables = {name: _link_table(path, name, t) for name, t in raw["links"].items()}
        params = HydroParams(
            density=raw["water"]["density"],
            links=tuple(p for p in tables.values() if p is not None),
            fin=_table(path, raw, "fin", FinParams),  # type: ignore[arg-type]
            gait=_table(path, raw, "gait", GaitParams),  # type: ignore[arg-type]
            hull=_table(path, raw, "hull", HullParams),  # type: ignore[arg-type]
            length=vehicle.get("length", scaling.REFERENCE_LENGTH),
            dry=tuple(name for name, p in tables.items() if p is None),
            added_mass_coriolis=raw["water"].get("added_mass_coriolis", True),
            munk_moment=raw["water"].get("munk_moment", True),
        )
    except (KeyError, TypeError) as err:
        raise ModelLoadError(path, f"missing or unexpected entry {err}") from err
    if not params.links:
        raise ModelLoadError(path, "no wetted link (every [links.<name>] is dry)")
    if length is None:
        return params
    length = check_positive("length", length)
    if "length" not in vehicle:
        raise InvalidParameterError(
            "length", length, f"a sidecar with [vehicle] length to scale from ({path} has none)"
        )
    return params.resized(length / params.length)
