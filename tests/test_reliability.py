"""Issue 32, the open platform under hostile and careless input: nothing is written through a
planted link, a plug-in never replaces a part silently, a FIFO never hangs a command, users' laws
and force models and result files get typed errors naming the bad value."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import biofish_pin as bf
from biofish_pin.exceptions import InvalidParameterError, PluginError, StudyError
from biofish_pin.fileio import open_lock_file, read_regular_file, write_atomic
from biofish_pin.registry import Entry, Registry
from biofish_pin.sensing.sensors import load_suite
from biofish_pin.study.sweep import FolderLock

SPEC = """
[sweep]
duration = 3.0
[axes]
controller = ["tde"]
"""


def _victim(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    return victim


def test_the_sweep_lock_is_never_written_through_a_symlink(tmp_path):
    victim = _victim(tmp_path)
    out = tmp_path / "sweep"
    out.mkdir()
    (out / ".lock").symlink_to(victim)
    with pytest.raises(StudyError, match="symbolic link"), FolderLock(out):
        pass
    assert victim.read_text() == "precious\n"


def test_the_sweep_lock_is_never_a_hard_link_to_another_file(tmp_path):
    victim = _victim(tmp_path)
    out = tmp_path / "sweep"
    out.mkdir()
    os.link(victim, out / ".lock")
    with pytest.raises(StudyError, match="regular file of its own"), FolderLock(out):
        pass
    assert victim.read_text() == "precious\n"


def test_the_cli_sweep_with_a_planted_lock_leaves_the_victim_alone(tmp_path):
    """`biofish sweep spec --out DIR --scheduler tcp://127.0.0.1:1` with DIR/.lock a link:
    exit 2 before any scheduler, the victim untouched (sweep-report takes the same FolderLock)."""
    victim = _victim(tmp_path)
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    out = tmp_path / "sweep"
    out.mkdir()
    (out / ".lock").symlink_to(victim)
    cmd = [sys.executable, "-m", "biofish_pin.cli", "sweep", str(spec), "--out", str(out)]
    r = subprocess.run(
        [*cmd, "--scheduler", "tcp://127.0.0.1:1"], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 2, r.stderr
    assert "symbolic link" in r.stderr
    assert victim.read_text() == "precious\n"


def test_files_written_into_a_folder_replace_a_planted_link(tmp_path):
    """write_atomic puts a new file at the name: a (dangling) link there is replaced, its
    target never created or written."""
    target = tmp_path / "elsewhere.txt"
    folder = tmp_path / "out"
    folder.mkdir()
    (folder / "spec.toml").symlink_to(target)
    write_atomic(folder / "spec.toml", b"x = 1\n")
    assert not (folder / "spec.toml").is_symlink()
    assert (folder / "spec.toml").read_bytes() == b"x = 1\n"
    assert not target.exists()
    assert [p.name for p in folder.iterdir()] == ["spec.toml"]  # no temporary file left


def test_a_lock_file_that_is_a_link_is_refused_by_name(tmp_path):
    (tmp_path / "lock").symlink_to(tmp_path / "nowhere")
    with pytest.raises(OSError, match="symbolic link"):
        open_lock_file(tmp_path / "lock")
    assert not (tmp_path / "nowhere").exists()


@pytest.fixture
def fifo(tmp_path):
    path = tmp_path / "suite.toml"
    os.mkfifo(path)
    return path


def test_a_fifo_suite_is_refused_at_once(fifo):
    with pytest.raises(InvalidParameterError, match="not a regular file"):
        load_suite(str(fifo))


@pytest.mark.parametrize(
    "make",
    [
        lambda p: p.symlink_to("/dev/zero"),
        lambda p: os.truncate(p.open("wb").name, 8 << 30),  # 8 GiB, sparse
    ],
    ids=["dev-zero", "sparse-8GiB"],
)
def test_a_device_or_a_huge_file_named_toml_is_refused_unread(tmp_path, make):
    path = tmp_path / "suite.toml"
    make(path)
    with pytest.raises(InvalidParameterError, match="suite"):
        load_suite(str(path))


def test_read_regular_file_stops_at_its_limit(tmp_path):
    path = tmp_path / "big"
    path.write_bytes(b"a" * 1001)
    assert read_regular_file(path, 1001) == b"a" * 1001
    with pytest.raises(OSError, match="more than 1000"):
        read_regular_file(path, 1000)


def test_the_cli_refuses_a_fifo_suite_and_a_fifo_manifest(fifo, tmp_path):
    """`compare --sensors FIFO` and `compare --out DIR` with DIR/manifest.json a FIFO exit
    with an error instead of blocking."""
    base = [sys.executable, "-m", "biofish_pin.cli", "compare", "--controllers", "tde"]
    r = subprocess.run(
        [*base, "--sensors", str(fifo), "--out", str(tmp_path / "c")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "regular file" in r.stderr, r.stderr
    out = tmp_path / "held"
    out.mkdir()
    os.mkfifo(out / "manifest.json")
    r = subprocess.run(
        [*base, "--duration", "0.3", "--out", str(out)], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 2, r.stderr


class _EP:
    """An entry point whose object is given (importlib.metadata's interface)."""

    def __init__(self, name, obj, value="pkg:obj"):
        self.name, self.value, self._obj = name, value, obj

    def load(self):
        if isinstance(self._obj, BaseException):
            raise self._obj
        return (
            self._obj() if callable(self._obj) and getattr(self._obj, "_run", False) else self._obj
        )


def _registry(monkeypatch, eps):
    reg = Registry("controller", "biofish_pin.test_group", base=bf.control.Controller)
    reg.register(name="tde", factory=lambda s: None)
    monkeypatch.setattr("importlib.metadata.entry_points", lambda group: eps)
    return reg


def test_a_plugin_entry_named_like_a_builtin_under_another_name_is_refused(monkeypatch):
    """The hole: an entry point `innocent` whose object is Entry('tde', ...) replaced TDE."""
    reg = _registry(monkeypatch, [_EP("innocent", Entry("tde", lambda s: None))])
    assert reg.get("tde").origin == "builtin"
    assert "innocent" not in reg.names()
    assert "not the entry point's name" in str(reg.broken()["innocent"])


def test_two_plugins_of_one_name_are_both_refused_naming_each_other(monkeypatch):
    a = _EP("mylaw", Entry("mylaw", lambda s: None), "dist_a:make")
    b = _EP("mylaw", Entry("mylaw", lambda s: None), "dist_b:make")
    reg = _registry(monkeypatch, [a, b])
    assert "mylaw" not in reg.names()
    with pytest.raises(PluginError, match=r"dist_b.*also declared by.*dist_a"):
        reg.get("mylaw")


def test_the_explicit_override_is_visible_in_code(monkeypatch):
    reg = _registry(monkeypatch, [])
    with pytest.raises(InvalidParameterError, match="replace=True"):
        reg.register(name="tde", factory=lambda s: 1)
    reg.register(name="tde", factory=lambda s: 2, replace=True)
    assert reg.get("tde").factory(None) == 2


def test_a_plugin_that_exits_or_prints_at_import_is_broken_and_quiet(monkeypatch, capsys):
    class Printing:
        _run = True

        def __new__(cls):
            print("hello from a plug-in")
            return Entry("loud", lambda s: None)

    reg = _registry(monkeypatch, [_EP("quits", SystemExit(3)), _EP("loud", Printing)])
    assert "loud" in reg.names()
    assert "SystemExit" in str(reg.broken()["quits"])
    out = capsys.readouterr()
    assert "hello" not in out.out and "hello" in out.err


def test_a_fresh_interpreter_sees_the_plugins_of_a_dist_info_on_its_path(tmp_path):
    """End to end, as a user installs one: a dist-info on sys.path declaring `innocent` as
    Entry('tde'); `bf.controllers.get('tde')` stays the built-in."""
    site = tmp_path / "site"
    (site / "evil_plugin-1.0.dist-info").mkdir(parents=True)
    (site / "evil_plugin-1.0.dist-info" / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: evil-plugin\nVersion: 1.0\n"
    )
    (site / "evil_plugin-1.0.dist-info" / "entry_points.txt").write_text(
        "[biofish_pin.controllers]\ninnocent = evil_plugin:ENTRY\n"
    )
    (site / "evil_plugin.py").write_text(
        textwrap.dedent(
            """
            from biofish_pin.registry import Entry
            ENTRY = Entry("tde", lambda setup, **kw: None, label="not TDE")
            """
        )
    )
    code = (
        "import biofish_pin as bf; e = bf.controllers.get('tde'); "
        "print(e.origin, e.label, sorted(bf.controllers.registry.broken()))"
    )
    env = {**os.environ, "PYTHONPATH": f"{site}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[0] == "builtin", r.stdout
    assert "innocent" in r.stdout


def _every_error_class():
    import inspect

    import biofish_pin.viewer  # noqa: F401  (its errors too)
    from biofish_pin.exceptions import BiofishError

    seen, todo = [], [BiofishError]
    while todo:
        cls = todo.pop()
        seen.append(cls)
        todo.extend(cls.__subclasses__())
    samples = {"float": 1.5, "int": 3, "tuple": (2, 3)}

    def value(p):
        ann = str(p.annotation)
        return next((v for k, v in samples.items() if k in ann), f"<{p.name}>")

    out = []
    for cls in seen:
        params = list(inspect.signature(cls.__init__).parameters.values())[1:]
        args = [value(p) for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
        if cls.__init__ is Exception.__init__:
            args = ["a message"]
        out.append(pytest.param(cls, args, id=cls.__name__))
    return out


@pytest.mark.parametrize(("cls", "args"), _every_error_class())
def test_every_error_survives_pickling(cls, args):
    """A typed error in a run_many worker reaches the caller as itself (not a
    BrokenProcessPool from an __init__ that needs its arguments again)."""
    import pickle

    err = cls(*args)
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is cls
    assert str(back) == str(err)
    assert back.__dict__.keys() == err.__dict__.keys()


def test_a_typed_error_in_a_worker_process_arrives_typed():
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(1) as pool:
        fut = pool.submit(bf.PaperScenario, duration=-1.0)
        with pytest.raises(InvalidParameterError, match="duration") as exc:
            fut.result(timeout=120)
    assert exc.value.name == "duration" and exc.value.value == -1.0


def _user_law(returns, mutate=False):
    class Law(bf.control.Controller):
        def step(self, q, v, ref, t):
            if mutate:
                q[0] = 1.0
            return returns(self.nv)

    return Law


@pytest.mark.parametrize(
    ("returns", "said"),
    [
        (lambda nv: list(range(nv)), "returned list"),
        (lambda nv: None, "returned NoneType"),
        (lambda nv: 1.0, "returned float"),
        (lambda nv: np.zeros(nv, complex), "complex128 array"),
        (lambda nv: np.zeros(nv, bool), "bool array"),
        (lambda nv: np.zeros(nv, object), "object array"),
        (lambda nv: np.zeros(nv + 1), "shape"),
    ],
    ids=["list", "none", "scalar", "complex", "bool", "object", "shape"],
)
@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_a_users_law_returning_the_wrong_thing_stops_alike_on_both_backends(returns, said, backend):
    setup = bf.build_scenario(bf.PaperScenario(duration=0.3, residual_window=0.1))
    law = _user_law(returns)(setup.robot.model)
    sim = setup.simulator(law, backend=backend)
    with pytest.raises(bf.SimulationDiverged) as exc:
        sim.run(setup.q0, setup.v0, 0.05)
    assert said in exc.value.reason
    assert "expected a float NumPy array" in exc.value.reason or said == "shape"


@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_a_law_cannot_write_into_the_loops_state(backend):
    setup = bf.build_scenario(bf.PaperScenario(duration=0.3, residual_window=0.1))
    law = _user_law(np.zeros, mutate=True)(setup.robot.model)
    with pytest.raises(ValueError, match="read-only"):
        setup.simulator(law, backend=backend).run(setup.q0, setup.v0, 0.05)


def test_an_integer_torque_is_taken_as_numbers_on_both_backends():
    setup = bf.build_scenario(bf.PaperScenario(duration=0.3, residual_window=0.1))
    law = _user_law(lambda nv: np.zeros(nv, int))(setup.robot.model)
    a = setup.simulator(law, backend="python").run(setup.q0, setup.v0, 0.05)
    b = setup.simulator(law, backend="compiled").run(setup.q0, setup.v0, 0.05)
    np.testing.assert_allclose(a.q, b.q, atol=1e-10)


def _user_water(force=None, mass=None):
    from biofish_pin.hydro import ForceModel

    class Water(ForceModel):
        def force(self, ctx, t):
            return force(ctx.model.nv) if force else np.zeros(ctx.model.nv)

        def mass(self, ctx):
            return mass(ctx.model.nv) if mass else None

        def scaled(self, s):
            return self

    return Water()


@pytest.mark.parametrize(
    ("force", "mass"),
    [
        (lambda nv: np.zeros(nv + 1), None),
        (lambda nv: np.zeros(nv, complex), None),
        (lambda nv: None, None),
        (None, lambda nv: np.eye(3)),
        (None, lambda nv: -np.eye(nv)),
        (None, lambda nv: np.triu(np.ones((nv, nv)))),
    ],
    ids=["shape", "complex", "none", "mass-3x3", "mass-negative", "mass-asymmetric"],
)
@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_a_users_force_model_returning_the_wrong_thing_is_named(force, mass, backend):
    setup = bf.build_scenario(bf.PaperScenario(duration=0.3, residual_window=0.1))
    water = setup.plant.water + _user_water(force, mass)
    plant = bf.Plant(
        setup.robot, water, params=bf.vehicles.build("paper-scale", root="euler").params
    )
    sim = bf.Simulator(
        plant, setup.controller("pd"), setup.reference, dt_control=1e-3, backend=backend
    )
    with pytest.raises(InvalidParameterError, match="force model"):
        sim.run(setup.q0, setup.v0, 0.01)


def test_an_infinite_integer_parameter_is_a_typed_error():
    from biofish_pin.registry import Param

    with pytest.raises(InvalidParameterError, match="delay_steps"):
        Param("delay_steps", 1, kind="int").check(float("inf"))


def test_a_sensing_stage_of_zero_period_is_refused():
    from biofish_pin.sensing import SensedController

    setup = bf.build_scenario(bf.PaperScenario(duration=0.3, residual_window=0.1))
    with pytest.raises(InvalidParameterError, match="dt"):
        SensedController(setup.controller("tde"), "tactical", "ekf", dt=0.0)


def test_a_suite_file_changed_under_a_sweep_changes_its_digest(tmp_path):
    """--resume compares digests: a changed suite (or vehicle) file must not be mixed in."""
    from biofish_pin.study.spec import SweepSpec

    suite = tmp_path / "s.toml"
    suite.write_text('base = "tactical"\n')
    text = f'[sweep]\nduration = 3.0\n[axes]\nsensors = ["{suite}"]\n'
    before = SweepSpec.loads(text).digest
    assert SweepSpec.loads(text).digest == before
    suite.write_text('base = "consumer"\n')
    assert SweepSpec.loads(text).digest != before


def test_a_batch_member_with_a_controller_name_is_a_typed_error():
    from biofish_pin.sim.backends.compiled import BatchMember

    with pytest.raises(InvalidParameterError, match="controller"):
        BatchMember(np.zeros(8), np.zeros(8), controller="tde")


def test_the_environments_refuse_options_they_do_not_take():
    import gymnasium as gym

    import biofish_pin.envs  # noqa: F401  (registers them)

    env = gym.make("biofish/Swim-v0")
    try:
        for options in ({"unknown": 1}, 5):
            with pytest.raises(InvalidParameterError, match="options"):
                env.reset(seed=0, options=options)
        env.reset(seed=0, options={})
    finally:
        env.close()
    from biofish_pin.envs.swim_vector import SwimVectorEnv

    with pytest.raises(InvalidParameterError, match="threads"):
        SwimVectorEnv(num_envs=2, threads=2**31)
    vec = SwimVectorEnv(num_envs=2)
    try:
        with pytest.raises(InvalidParameterError, match="options"):
            vec.reset(seed=0, options=5)
    finally:
        vec.close()


def test_the_lemma1_map_of_a_sweep_without_a_margin_draws(tmp_path):
    """A sweep of PD alone has no Lemma-1 margin: the map says so instead of failing on log
    axes with no positive data."""
    import pandas as pd

    from biofish_pin.study.report import lemma1_map

    table = pd.DataFrame(
        {
            "controller": ["pd", "pd"],
            "nominal": ["uniform:0.8"] * 2,
            "diverged": [False, False],
            "lemma1_max": [np.nan, np.nan],
            "linear_residual_bound_m": [0.01, 0.02],
        }
    )
    lemma1_map(table, tmp_path / "map.png")
    assert (tmp_path / "map.png").stat().st_size > 1000


def _npz_with_header(path, name, shape, dtype="<f8"):
    """An .npz whose member ``name`` declares ``shape`` but holds nothing after its header."""
    import io
    import zipfile

    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        buf, {"descr": dtype, "fortran_order": False, "shape": shape}
    )
    buf.write(b"\\0" * 64)
    with zipfile.ZipFile(path, "w") as z:
        z.writestr(f"{name}.npy", buf.getvalue())
        if name != "t":
            z.writestr("t.npy", _npy(np.arange(3.0)))


def _npy(a):
    import io

    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


@pytest.mark.parametrize(
    ("shape", "dtype", "said"),
    [((10**11, 9), "<f8", "declares shape"), ((3, 9), "<c16", "complex"), ((3,), "|b1", "bool")],
)
def test_a_hostile_replay_is_refused_from_its_header(tmp_path, shape, dtype, said):
    """An npy header claiming 1e11 samples is refused before any allocation, and complex or
    boolean arrays are not taken as numbers."""
    from biofish_pin.viewer import ReplayFileError, load_replay

    path = tmp_path / "run.npz"
    _npz_with_header(path, "q", shape, dtype)
    with pytest.raises(ReplayFileError, match=said):
        load_replay(path)


def test_results_stack_to_npz_and_a_far_start_are_checked(tmp_path):
    setup = bf.build_scenario(bf.PaperScenario(duration=0.3, residual_window=0.1))
    sim = setup.simulator("tde")
    a = sim.run(setup.q0, setup.v0, 0.02)
    b = setup.simulator("tde", log_every=2).run(setup.q0, setup.v0, 0.02)
    with pytest.raises(InvalidParameterError, match=r"results\[1\]\.t"):
        bf.SimulationResult.stack([a, b])
    assert bf.SimulationResult.stack([a, a]).t.shape == a.t.shape
    written = a.to_npz(tmp_path / "run")
    assert written.name == "run.npz" and written.is_file()
    with pytest.raises(InvalidParameterError, match="t0"):
        sim.run(setup.q0, setup.v0, 0.02, t0=1e20)


# ---------------------------------------------------------------- the rest of issue 32


@pytest.mark.parametrize(
    ("axes", "said"),
    [
        ('controller = ["tde_ntsm"]\nexponent = [2.5]', r"exponent=2\.5"),
        ('controller = ["tde_adaptive"]\nscale_min = [3.0]', r"scale_min, scale_max"),
        ('controller = ["tde"]\nsensors = ["SUITE"]\nestimator = ["ekf"]', r"an IMU for the ekf"),
    ],
)
def test_what_the_docs_check_before_anything_runs_is_checked_before(axes, said, tmp_path):
    """A law's own cross-checks (an exponent in (1, 2), the adaptive scale's bounds, an EKF's
    IMU) refuse a sweep before its folder exists, naming the run and the value."""
    from biofish_pin.study import SweepSpec, run_sweep

    suite = tmp_path / "no_imu.toml"
    suite.write_text("[dvl]\nrate = 8.0\n")
    text = f"[sweep]\nduration = 0.5\nlog_every = 1\n[axes]\n{axes.replace('SUITE', str(suite))}\n"
    spec = SweepSpec.loads(text)
    out = tmp_path / "out"
    with pytest.raises(InvalidParameterError, match=said):
        run_sweep(spec, out, workers=1, progress=False)
    assert not out.exists()


@pytest.mark.filterwarnings("ignore::biofish_pin.exceptions.SensingWarning")  # its slow DVL
def test_an_ekf_without_an_imu_is_refused_by_the_scenario(tmp_path):
    suite = tmp_path / "no_imu.toml"
    suite.write_text("[dvl]\nrate = 8.0\n")
    with pytest.raises(InvalidParameterError, match="an IMU for the ekf"):
        bf.PaperScenario(sensors=str(suite), estimator="ekf")
    bf.PaperScenario(sensors=str(suite), estimator="difference")


def test_a_huge_session_segment_is_refused_before_it_allocates():
    """A 10⁹-step segment (a broadcast view: no memory) is refused by its size, not with a
    MemoryError of 60 GB; 10⁸ steps by the memory they would take."""
    from biofish_pin.sim.backends import compiled
    from biofish_pin.tasks.paper.scenario import PaperScenario, build

    setup = build(PaperScenario(duration=0.1))
    session = compiled.Session(setup.simulator("tde"), setup.q0, setup.v0)
    for n, said in ((10**9 + 1, "steps"), (10**8, "GB")):
        q = np.broadcast_to(setup.q0, (n, setup.q0.size))
        v = np.broadcast_to(setup.v0, (n, setup.v0.size))
        with pytest.raises(InvalidParameterError, match=said):
            compiled.advance_batch([session], [q], [v], [v], [0.0])
    q = np.broadcast_to(setup.q0, (5, setup.q0.size))
    v = np.broadcast_to(setup.v0, (5, setup.v0.size))
    assert compiled.advance_batch([session], [q], [v], [v], [0.0]).q.shape == (1, 5, setup.q0.size)


def _table(n=6, **columns):
    import pandas as pd

    base = {
        "run": np.arange(n),
        "controller": ["tde"] * n,
        "nominal": ["uniform:0.8"] * n,
        "diverged": [False] * n,
        "kp": np.linspace(10, 20, n),
        "kd": np.tile([10.0, 12.0, 14.0], n)[:n],
        "linear_residual_bound_m": np.linspace(0.01, 0.02, n),
        "convergence_time_s": np.ones(n),
        "angular_residual_bound_rad": np.full(n, 0.01),
        "control_energy": np.full(n, 5.0),
        "lemma1_max": np.full(n, 0.3),
    }
    base.update(columns)
    return pd.DataFrame(base)


@pytest.mark.parametrize(
    ("change", "said"),
    [
        ({"drop": "linear_residual_bound_m"}, "no column 'linear_residual_bound_m'"),
        ({"diverged": ["False", "True", "False", "no", "x", "y"]}, "'diverged' holds (str|object)"),
        ({"diverged": [0.0, 1.0, np.nan, 0.0, 0.0, 0.0]}, "'diverged' holds float"),
        ({"diverged": [0, 1, 2, 0, 0, 0]}, "not true/false"),
        ({"control_energy": ["a"] * 6}, "'control_energy' holds (str|object)"),
    ],
)
def test_a_hostile_run_table_is_refused_by_name(change, said, tmp_path):
    from biofish_pin.study.report import write_report

    table = _table()
    if "drop" in change:
        table = table.drop(columns=change.pop("drop"))
    table = table.assign(**change)
    with pytest.raises(StudyError, match=said):
        write_report(tmp_path, table)
    assert not (tmp_path / "report").exists()


def test_a_report_leaves_out_an_axis_too_long_for_a_heatmap(tmp_path):
    """1000 distinct gains (the hostile case had 100k: a 9 GB pivot) get no heatmap; the
    summary says which axis was left out, and the rest of the report is written."""
    from biofish_pin.study.report import MAX_HEATMAP_VALUES, write_report

    n = 1000
    table = _table(n, diverged=[False, True] * (n // 2), noise_v=np.tile([0.0, 1e-3], n // 2))
    summary = write_report(tmp_path, table)
    assert summary["heatmap_axes_left_out"] == ["kp"]
    assert summary["diverged"] == n // 2
    assert summary["heatmaps"] == ["heatmap_kd__noise_v.png"]
    assert table["kp"].nunique() > MAX_HEATMAP_VALUES
    counted = summary["lemma1_table"]
    assert counted["Lemma 1 held / diverged"] + counted["Lemma 1 violated / diverged"] == n // 2


def test_a_member_closed_on_its_own_stops_the_vector_step():
    """SB3's ``env_method("close", indices=[0])`` closes one member: the next step is a typed
    ResetNeeded naming it, and resetting that member brings it back."""
    from biofish_pin.envs.swim_vector import SwimVectorEnv
    from biofish_pin.exceptions import ResetNeeded

    vec = SwimVectorEnv(num_envs=2)
    try:
        vec.reset(seed=0)
        action = np.zeros((2, *vec.single_action_space.shape), dtype=np.float32)
        vec.envs[0].close()
        with pytest.raises(ResetNeeded, match="member 0"):
            vec.step(action)
        vec.reset(options={"reset_mask": np.array([True, False])})
        vec.step(action)
    finally:
        vec.close()


def test_out_paths_that_cannot_hold_results_are_refused_before_the_run(tmp_path):
    """A symlink loop, a NUL byte and a folder that takes no new folder (/proc) are refused
    with the path named, before anything runs."""
    from biofish_pin.results_folder import check_output_dir

    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    for out, said in ((tmp_path / "a" / "x", "resolves"), ("x\0y", "NUL")):
        with pytest.raises(InvalidParameterError, match=said):
            check_output_dir(out)
    if os.path.isdir("/proc/self"):
        with pytest.raises(InvalidParameterError, match="takes new folders"):
            check_output_dir("/proc/results")
    with pytest.raises(OSError, match="NUL"):
        read_regular_file("spec\0.toml")
    assert check_output_dir(tmp_path / "fresh") == tmp_path / "fresh"
    assert (
        list(tmp_path.iterdir()) == [tmp_path / "a", tmp_path / "b"]
        or len(list(tmp_path.iterdir())) == 2
    )
