"""The sweep specification: a ``[sweep]`` table of settings and an ``[axes]`` table.

The runs are the product of the axes times ``samples`` seeded perturbations of the Table I
base pose.  Everything is checked here, before anything runs: an unknown axis or setting,
a wrong type, an empty axis or an impossible value is an
:class:`~biofish_pin.exceptions.InvalidParameterError` naming it.

The ``controller`` axis takes every registered law (:mod:`biofish_pin.control.registry`, plug-ins
included).  The controller axes (:data:`CONTROLLER_AXES`) are parameters of the laws; an
axis that is not a parameter of a run's law (the TDE-only ``delay_steps``, ``noise_q``,
``noise_v``, ``filter_time_constant``) is recorded as missing for that run and its duplicates
dropped: a sweep over ``delay_steps = [1, 2, 4]`` and both paper controllers runs CTC-PD once
per sample, not three times.
"""

from __future__ import annotations

import errno
import functools
import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import metrics
from ..control import registry as controllers
from ..exceptions import InvalidParameterError, ModelLoadError
from ..fileio import read_regular_file
from ..model import PAPER_COORDINATES, ROOTS
from ..nominals import parse_nominal
from ..resources import MAX_CONTROL_STEPS, MAX_LOG_BYTES, human_bytes
from ..sim.backends.compiled import BACKENDS
from ..sim.config import run_bytes
from ..tasks.paper.scenario import (
    TABLE_I_Q0,
    TAILS,
    PaperScenario,
    check_vehicle,
    controller_name,
    suite_estimator,
    vehicle_settings,
)
from ..vehicles import default_sidecar, is_description

#: Half-widths of the default box of initial-pose perturbations around Table I:
#: x, y, z [m] and the three Euler angles [rad].
DEFAULT_BOX = (0.1, 0.1, 0.1, 0.1, 0.1, 0.1)
#: Axes that are parameters of a control law (given to its factory when the law has them).
CONTROLLER_AXES = ("kp", "kd", "delay_steps", "noise_q", "noise_v", "filter_time_constant")


def _law_params(laws: list) -> dict[str, Any]:
    """The declared parameters of the controllers named in ``laws`` that are not an axis of
    :data:`AXES` (a registered law's own parameters can be swept too)."""
    out: dict[str, Any] = {}
    for name in laws:
        if isinstance(name, str) and name in controllers.registry:
            for p in controllers.get(name).params:
                if p.name not in AXES and p.name != "seed":
                    out.setdefault(p.name, p)
    return out


def _int_at_least(low: int) -> Any:
    def check(name: str, x: Any) -> int:
        if isinstance(x, bool) or not isinstance(x, int) or x < low:
            raise InvalidParameterError(name, x, f"an integer >= {low}")
        return int(x)

    return check


def _number(name: str, x: Any, *, low: float, strict: bool) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise InvalidParameterError(name, x, "a number")
    x = float(x)
    if not math.isfinite(x) or x < low or (strict and x == low):
        relation = ">" if strict else ">="
        raise InvalidParameterError(name, x, f"a finite number {relation} {low:g}")
    return x


def _positive(name: str, x: Any) -> float:
    return _number(name, x, low=0.0, strict=True)


def _non_negative(name: str, x: Any) -> float:
    return _number(name, x, low=0.0, strict=False)


def _finite(name: str, x: Any) -> float:
    return _number(name, x, low=-math.inf, strict=False)


def _controller(name: str, x: Any) -> str:
    if not isinstance(x, str):
        raise InvalidParameterError(name, x, f"one of {controllers.names()}")
    return controller_name(x)


def _nominal(name: str, x: Any) -> str:
    if not isinstance(x, str):
        raise InvalidParameterError(name, x, "a family string such as 'uniform:0.8'")
    return str(parse_nominal(x))


def _boolean(name: str, x: Any) -> bool:
    if not isinstance(x, bool):
        raise InvalidParameterError(name, x, "true or false")
    return x


def _sensors(name: str, x: Any) -> str:
    from ..sensing.sensors import load_suite

    if not isinstance(x, str):
        raise InvalidParameterError(name, x, "a sensor suite name or a .toml path")
    load_suite(x, what=name)
    return x


def _estimator(name: str, x: Any) -> str:
    from ..sensing import estimation

    if x not in estimation.names():
        raise InvalidParameterError(name, x, f"one of {estimation.names()}")
    return str(x)


def _vehicle(name: str, x: Any) -> str:
    try:
        return check_vehicle(x)
    except InvalidParameterError as err:
        raise InvalidParameterError(name, x, err.expected) from None


#: Every axis: its check and its value when the spec does not sweep it (``vehicle``: the
#: ``[sweep]`` setting).
AXES: dict[str, tuple[Any, Any]] = {
    "vehicle": (_vehicle, None),
    "controller": (_controller, "tde"),
    "nominal": (_nominal, "uniform:0.8"),
    "delay_steps": (_int_at_least(1), 1),
    "kp": (_positive, None),  # None: the scenario's gain of that controller
    "kd": (_positive, None),
    "noise_q": (_non_negative, 0.0),
    "noise_v": (_non_negative, 0.0),
    "filter_time_constant": (_non_negative, 0.0),
    "disturbance_scale": (_non_negative, 1.0),
    "current_speed": (_finite, 0.0),
    "saturation": (_boolean, True),
    "sensors": (_sensors, "ideal"),
    "estimator": (_estimator, None),  # None: the suite's default (suite_estimator)
}


def _choice(choices: tuple, optional: bool = False) -> Any:
    def check(name: str, x: Any) -> str | None:
        if optional and x is None:  # the canonical form's "not given"
            return None
        if x not in choices:
            raise InvalidParameterError(name, x, f"one of {choices}")
        return str(x)

    return check


#: Every setting of the ``[sweep]`` table: its check and default.
SETTINGS: dict[str, tuple[Any, Any]] = {
    "duration": (_positive, 10.0),
    "vehicle": (lambda name, x: _vehicle(name, x), "paper-scale"),
    # None: what each vehicle needs (tasks.paper.scenario.vehicle_settings), else euler, beating
    "root": (_choice(ROOTS, optional=True), None),
    "tail": (_choice(TAILS, optional=True), None),
    "plant_substeps": (_int_at_least(1), 4),
    "samples": (_int_at_least(1), 1),
    "seed": (_int_at_least(0), 0),
    "log_every": (_int_at_least(1), 10),
    "lemma1_every": (_int_at_least(1), 1),
    "chunk_size": (_int_at_least(1), None),  # None: sized by memory (chunk_size_for)
    "backend": (_choice(BACKENDS), "auto"),
    "box": (None, None),  # checked by _box
}

EXAMPLE = """\
# A biofish sweep (`biofish sweep THIS.toml --out DIR`).  The runs are the product of the
# [axes] values times `samples` perturbed initial base poses.

[sweep]
duration = 10.0          # simulated time of each run [s]
vehicle = "paper-scale"  # "paper-scale" (1.6 m) or "fish" (0.5 m)
root = "euler"           # base joint: "euler" or "freeflyer" (default: what each vehicle needs)
tail = "beating"         # "beating" or "locked" (default: locked for a vehicle without a gait)
plant_substeps = 4       # plant steps per 1 ms control step
samples = 4              # initial poses per axis combination (1 and no box: Table I exactly)
seed = 0                 # of the perturbations and of the sensor noise
log_every = 10           # keep every 10th control step (metrics use the kept samples)
lemma1_every = 1         # Lemma-1 margin at every kept step
chunk_size = 25          # runs per task handed to the compiled batch (default: by memory)
backend = "auto"         # "auto", "compiled" or "python"
# half-widths of the uniform box around Table I: x, y, z [m], roll, pitch, yaw [rad]
box = [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]

[axes]                   # each key an axis, each value the list of its values
controller = ["tde", "ctc_pd"]
nominal = ["uniform:0.8", "split:rigid=0.8,added_mass=0.5", "constant:0.8"]
delay_steps = [1, 2]     # TDE only: gamma = L * 1 ms
# kp = [18.0]            # TDE: K_P, CTC-PD: K_p (default: Table II)
# kd = [12.0]            # TDE: K_D, CTC-PD: K_v
# noise_q = [0.0]        # TDE only: measurement noise std [m, rad]
# noise_v = [0.0]        # TDE only: [m/s, rad/s]
# filter_time_constant = [0.0]  # TDE only: low-pass on the acceleration estimate [s]
disturbance_scale = [1.0]       # factor on the paper disturbance
current_speed = [0.0]    # uniform current along world x [m/s] (the nominal never sees it)
saturation = [true]      # tail joints limited to their URDF efforts
"""


@dataclass(frozen=True)
class SweepSpec:
    """A checked sweep specification (build with :meth:`from_dict` or :meth:`load`).

    Attributes:
        settings: the ``[sweep]`` table, every setting present.
        axes: the ``[axes]`` table, axis → tuple of checked values (only the swept ones).
        text: the TOML text it came from (written to ``DIR/spec.toml``), if any.
    """

    settings: dict
    axes: dict
    text: str = field(default="", compare=False)

    @classmethod
    def from_dict(cls, raw: Any, text: str = "") -> SweepSpec:
        """Check a parsed spec (``{"sweep": {...}, "axes": {...}}``)."""
        if not isinstance(raw, dict):
            raise InvalidParameterError("spec", type(raw).__name__, "a table")
        unknown = sorted(set(raw) - {"sweep", "axes"})
        if unknown:
            raise InvalidParameterError("spec", unknown[0], "the tables [sweep] and [axes]")
        sweep, axes = raw.get("sweep", {}), raw.get("axes", {})
        for name, table in (("[sweep]", sweep), ("[axes]", axes)):
            if not isinstance(table, dict):
                raise InvalidParameterError(name, table, "a table")
        settings: dict[str, Any] = {}
        for key in sweep:
            if key not in SETTINGS:
                raise InvalidParameterError(
                    f"sweep.{key}", sweep[key], f"a setting in {list(SETTINGS)}"
                )
        for key, (check, default) in SETTINGS.items():
            if key == "box":
                continue
            settings[key] = check(f"sweep.{key}", sweep[key]) if key in sweep else default
        settings["box"] = _box(sweep.get("box"), settings["samples"])
        checked: dict[str, tuple] = {}
        laws = axes.get("controller", [AXES["controller"][1]])
        extra = _law_params(laws if isinstance(laws, list) else [])
        for key, values in axes.items():
            if key not in AXES and key not in extra:
                raise InvalidParameterError(
                    f"axes.{key}",
                    values,
                    f"an axis in {list(AXES)} or a parameter of a swept controller "
                    f"({sorted(extra)})",
                )
            if not isinstance(values, list):
                raise InvalidParameterError(f"axes.{key}", values, "a list of values")
            if not values:
                raise InvalidParameterError(f"axes.{key}", values, "at least one value")
            if key in AXES:
                vals = tuple(AXES[key][0](f"axes.{key}[{i}]", v) for i, v in enumerate(values))
            else:  # a registered controller's own parameter, checked by its declaration
                vals = tuple(extra[key].check(v, f"axes.{key}[{i}] ") for i, v in enumerate(values))
            if len(set(vals)) != len(vals):
                raise InvalidParameterError(f"axes.{key}", values, "each value once")
            checked[key] = vals
        _check_size(settings, checked)
        spec = cls(settings, checked, text)
        spec.scenario()  # the scenario of the spec is valid (e.g. duration long enough)
        window = metrics.residual_window(settings["duration"])
        kept = window / (settings["log_every"] * 1e-3)
        if kept < metrics.MIN_WINDOW_SAMPLES:
            raise InvalidParameterError(
                "sweep.log_every",
                settings["log_every"],
                f"a decimation that keeps at least {metrics.MIN_WINDOW_SAMPLES} samples in the "
                f"residual window of {window:g} s",
            )
        return spec

    @classmethod
    def load(cls, path: str | Path) -> SweepSpec:
        """Read and check a TOML spec file (UTF-8, at most :data:`MAX_SPEC_BYTES`).

        Raises:
            ModelLoadError: the file is missing, not a regular file, too large, not UTF-8 or
                not TOML.
            InvalidParameterError: a bad setting or axis.
        """
        path = Path(path)
        if path.is_dir():
            raise ModelLoadError(
                path, "a folder, not a sweep spec (a TOML file)", what="sweep spec"
            )
        try:
            data = read_regular_file(path, MAX_SPEC_BYTES)
        except OSError as err:
            if err.errno == errno.EINVAL:
                why = "not a regular file (a sweep spec is a TOML file)"
            elif err.errno == errno.EFBIG:
                why = f"{err.strerror}: a sweep spec is a small TOML file (<= {MAX_SPEC_BYTES})"
            else:
                why = f"file not readable ({err.strerror})"
            raise ModelLoadError(path, why, what="sweep spec") from err
        return cls.loads(_decode(data, path), path)

    @classmethod
    def loads(cls, text: str, path: str | Path = "<spec>") -> SweepSpec:
        """Check a spec given as TOML text."""
        if not isinstance(text, str):
            raise InvalidParameterError("text", type(text).__name__, "TOML text (a str)")
        try:
            raw = tomllib.loads(text)
        except tomllib.TOMLDecodeError as err:
            raise ModelLoadError(Path(path), f"malformed TOML ({err})", what="sweep spec") from err
        except RecursionError as err:
            raise ModelLoadError(
                Path(path), "TOML nested too deeply to be a sweep spec", what="sweep spec"
            ) from err
        return cls.from_dict(raw, text)

    def estimate(self) -> dict:
        """What the sweep will need, before it runs: ``runs``, ``chunks``, ``run_bytes``
        and ``chunk_bytes`` (the memory of one run's and one chunk's logs, per worker)
        [bytes], and ``cpu_seconds`` (one core at :data:`STEP_SECONDS`) [s]."""
        e = _estimate(self.settings, len(self.runs()))
        e["chunks"] = len(self.chunks())  # chunks never mix vehicles or actuator settings
        return e

    def canonical(self) -> dict:
        """The checked spec as plain JSON data (what the hash covers), with the SHA-256 of
        every file it names (sensor suites, vehicle descriptions and their sidecars): a
        file changed under a sweep makes ``--resume`` refuse instead of mixing rows."""
        out: dict[str, Any] = {
            "sweep": dict(self.settings),
            "axes": {k: list(v) for k, v in self.axes.items()},
        }
        files = self.files()
        if files:
            out["files"] = files
        return out

    def files(self) -> dict[str, str]:
        """The files the spec names, each with the SHA-256 of its content."""
        names = [*self.axes.get("sensors", ()), *self.axes.get("vehicle", ())]
        names.append(self.settings["vehicle"])
        out: dict[str, str] = {}
        for name in names:
            suite = isinstance(name, str) and name.lower().endswith(".toml")
            if not (suite or is_description(name)):
                continue
            paths = [Path(name)]
            if name.lower().endswith(".urdf"):
                paths.append(default_sidecar(Path(name)))
            for path in paths:
                try:
                    data = read_regular_file(path)
                except OSError as err:
                    raise InvalidParameterError(
                        "file", str(path), f"a readable file ({err.strerror})"
                    ) from None
                out[str(path)] = hashlib.sha256(data).hexdigest()
        return out

    @functools.cached_property
    def digest(self) -> str:
        """SHA-256 of the canonical spec: a resumed sweep must have the same one."""
        blob = json.dumps(self.canonical(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()

    def scenario(self, saturation: bool = True) -> PaperScenario:
        """The shared scenario of the runs (vehicle, root, tail, duration, sub-steps)."""
        return scenario_of(self.settings, saturation)

    def perturbations(self) -> np.ndarray:
        """``(samples, 6)`` offsets of the Table I pose [m, rad], seeded."""
        s = self.settings
        box = s["box"]
        if box is None:
            return np.zeros((1, 6))
        rng = np.random.default_rng(s["seed"])
        return rng.uniform(-1.0, 1.0, size=(s["samples"], 6)) * np.asarray(box)

    def runs(self) -> list[dict]:
        """Every run: its axis values (None where an axis does not apply), sample index and
        initial-pose offset, in a fixed order; ``run`` numbers them."""
        extra = [k for k in self.axes if k not in AXES]  # the laws' own parameters
        names = [*AXES, *extra]
        default = {**{k: v[1] for k, v in AXES.items()}, "vehicle": self.settings["vehicle"]}
        values = [self.axes[k] if k in self.axes else (default[k],) for k in names]
        combos: list[dict] = []
        seen: set = set()
        for combo in itertools.product(*values):
            c: dict[str, Any] = dict(zip(names, combo, strict=True))
            own = {p.name for p in controllers.get(c["controller"]).params}
            for axis in (*CONTROLLER_AXES, *extra):
                if axis not in own:
                    c[axis] = None
            if c["sensors"] == "ideal":  # the exact state: no estimator
                c["estimator"] = None
            elif c["estimator"] is None:  # the suite's own (ekf behind an IMU)
                c["estimator"] = suite_estimator(c["sensors"])
            key = tuple(c.values())
            if key not in seen:
                seen.add(key)
                combos.append(c)
        dq = self.perturbations()
        out = []
        for c in combos:
            for k in range(len(dq)):
                row: dict[str, Any] = dict(c, sample=k)
                row.update(
                    {f"dq0_{n}": float(x) for n, x in zip(PAPER_COORDINATES, dq[k], strict=True)}
                )
                out.append(row)
        for i, r in enumerate(out):
            r["run"] = i
        return out

    def chunks(self) -> list[list[dict]]:
        """The runs cut into tasks of ``chunk_size`` runs sharing one vehicle and one actuator
        setting."""
        size = self.settings["chunk_size"]
        groups: dict[tuple[str, bool], list[dict]] = {}
        for r in self.runs():
            groups.setdefault((r["vehicle"], r["saturation"]), []).append(r)
        return [g[i : i + size] for g in groups.values() for i in range(0, len(g), size)]


#: Largest spec file read [bytes] (a spec is a few lines; this refuses a wrong file early).
MAX_SPEC_BYTES = 1 << 20
#: Most runs in one sweep (the run table is held in memory; split larger studies).
MAX_SWEEP_RUNS = 100_000
#: Most memory of one chunk's logs on a worker [bytes] (a given ``chunk_size`` above it is
#: refused; the default ``chunk_size`` keeps a chunk under a quarter of it).
MAX_CHUNK_BYTES = MAX_LOG_BYTES
#: Default runs per chunk when memory allows.
CHUNK_RUNS = 25
#: Wall time of one control step on one core of this project's 2-core reference machine
#: with 4 plant sub-steps (compiled batch, TDE, metrics included) [s]: the time estimate.
STEP_SECONDS = 25e-6


def _decode(data: bytes, path: Path) -> str:
    try:
        return data.decode("utf-8-sig")  # a UTF-8 byte-order mark is allowed
    except UnicodeDecodeError as err:
        bom = {b"\xff\xfe": "UTF-16-LE", b"\xfe\xff": "UTF-16-BE"}.get(data[:2])
        what = f"a {bom} file" if bom else f"byte 0x{data[err.start]:02x} at offset {err.start}"
        raise ModelLoadError(
            path, f"not UTF-8 text ({what}); TOML files are UTF-8", what="sweep spec"
        ) from err


@functools.lru_cache(maxsize=8)
def _sizes(root: str, vehicle: str) -> tuple[int, int]:
    from .. import vehicles

    model = vehicles.resolve(vehicle, root=root).model
    return model.nq, model.nv


def vehicle_scenario_settings(settings: dict, vehicle: str) -> dict[str, str]:
    """The root and tail of ``vehicle``'s runs: the ``[sweep]`` ones where given, else what
    the vehicle needs (the free-flyer root for thrusters, fins and propellers; a locked tail
    without a gait), else the paper's (``euler``, ``beating``)."""
    needs = vehicle_settings(vehicle)
    return {
        key: settings[key] if settings[key] is not None else needs.get(key, default)
        for key, default in (("root", "euler"), ("tail", "beating"))
    }


def _run_bytes(settings: dict) -> float:
    root = vehicle_scenario_settings(settings, settings["vehicle"])["root"]
    nq, nv = _sizes(root, settings["vehicle"])
    return run_bytes(nq, nv, settings["duration"] / 1e-3, settings["log_every"])


def chunk_size_for(settings: dict) -> int:
    """Runs per chunk by memory: :data:`CHUNK_RUNS`, fewer when a chunk's logs would
    exceed a quarter of :data:`MAX_CHUNK_BYTES`."""
    per = _run_bytes(settings)
    return int(max(1, min(CHUNK_RUNS, (MAX_CHUNK_BYTES / 4) // per)))


def _estimate(settings: dict, runs: float) -> dict:
    per = _run_bytes(settings)
    size = settings["chunk_size"] or chunk_size_for(settings)
    steps = settings["duration"] / 1e-3 + 1
    return {
        "runs": int(runs) if math.isfinite(runs) else runs,
        "chunks": math.ceil(runs / size) if math.isfinite(runs) else runs,
        "run_bytes": per,
        "chunk_bytes": per * min(size, runs),
        "cpu_seconds": runs * steps * STEP_SECONDS * settings["plant_substeps"] / 4,
    }


def describe_estimate(e: dict) -> str:
    """One line of :meth:`SweepSpec.estimate`."""
    return (
        f"{e['runs']} runs in {e['chunks']} chunks, {human_bytes(e['chunk_bytes'])} of logs per "
        f"chunk and worker, about {e['cpu_seconds'] / 3600:.3g} core-hours"
    )


def _check_size(settings: dict, axes: dict) -> None:
    """Refuse, before any work, a sweep too large for memory (its runs, a run, a chunk)."""
    samples = 1 if settings["box"] is None else settings["samples"]
    bound = float(samples) * math.prod(len(v) for v in axes.values())
    e = _estimate(settings, bound)
    if bound > MAX_SWEEP_RUNS:
        raise InvalidParameterError(
            "spec",
            f"{bound:.0f} runs",
            f"at most {MAX_SWEEP_RUNS} runs per sweep ({describe_estimate(e)}): fewer axis "
            "values or samples, or split the study into several specs",
        )
    if settings["duration"] / 1e-3 > MAX_CONTROL_STEPS:
        raise InvalidParameterError(
            "sweep.duration",
            settings["duration"],
            f"at most {MAX_CONTROL_STEPS:.0e} control steps ({MAX_CONTROL_STEPS * 1e-3:.3g} s)",
        )
    if e["run_bytes"] > MAX_CHUNK_BYTES:
        need = math.ceil(e["run_bytes"] * settings["log_every"] / MAX_CHUNK_BYTES)
        raise InvalidParameterError(
            "sweep.duration",
            settings["duration"],
            f"runs whose log fits in {human_bytes(MAX_CHUNK_BYTES)} (one run needs "
            f"{human_bytes(e['run_bytes'])} at log_every={settings['log_every']}: "
            f"log_every = {need} or more)",
        )
    if settings["chunk_size"] is None:
        settings["chunk_size"] = chunk_size_for(settings)
    elif e["chunk_bytes"] > MAX_CHUNK_BYTES:
        fit = int(MAX_CHUNK_BYTES // e["run_bytes"])
        raise InvalidParameterError(
            "sweep.chunk_size",
            settings["chunk_size"],
            f"a chunk whose logs fit in {human_bytes(MAX_CHUNK_BYTES)} per worker (this one "
            f"needs {human_bytes(e['chunk_bytes'])}: chunk_size <= {fit}, or leave it out to "
            "size chunks by memory)",
        )


def scenario_of(
    settings: dict, saturation: bool = True, vehicle: str | None = None
) -> PaperScenario:
    """The :class:`PaperScenario` of a spec's ``[sweep]`` settings, one actuator setting and
    one vehicle (None: the ``[sweep]`` one)."""
    vehicle = settings["vehicle"] if vehicle is None else vehicle
    where = vehicle_scenario_settings(settings, vehicle)
    return PaperScenario(
        vehicle=vehicle,
        root=where["root"],
        tail=where["tail"],
        duration=settings["duration"],
        plant_substeps=settings["plant_substeps"],
        actuator_limits=saturation,
    )


def _box(value: Any, samples: int) -> tuple | None:
    if value is None:
        return None if samples == 1 else DEFAULT_BOX
    if not isinstance(value, list) or len(value) != 6:
        raise InvalidParameterError(
            "sweep.box", value, "six half-widths [x, y, z, roll, pitch, yaw] [m, rad]"
        )
    box = tuple(_non_negative(f"sweep.box[{i}]", x) for i, x in enumerate(value))
    q0 = np.asarray(TABLE_I_Q0)
    if abs(q0[4]) + box[4] >= 0.5 * np.pi - 1e-3:
        raise InvalidParameterError("sweep.box", value, "a pitch half-width keeping |θ| < π/2")
    return box
