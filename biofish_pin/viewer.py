r"""meshcat visualisation of the vehicle, served headless, and offline HTML replays.

Built on :class:`pinocchio.visualize.MeshcatVisualizer` (which loads the visual
model); this module adds what a swimming-fish replay needs:

* a meshcat server bound to 127.0.0.1 in a subprocess (no ``open=True``,
  nothing needing ``$DISPLAY``; meshcat serves its own JavaScript), on a chosen
  web port (busy: :class:`ViewerError`) or the next free one;
* :meth:`VehicleViewer.animate`: a meshcat animation of a
  :class:`~biofish_pin.sim.simulator.SimulationResult` (real time or faster) that
  starts playing by itself, with the camera framing and following the vehicle,
  the reference and travelled paths as lines, and optionally the Lighthill
  force at the fin as an arrow;
* :meth:`VehicleViewer.static_html`: a self-contained HTML replay that opens offline;
* :meth:`VehicleViewer.jupyter_cell`: the viewer embedded in a notebook.
"""

from __future__ import annotations

import atexit
import contextlib
import io
import ipaddress
import os
import signal
import subprocess
import sys
import threading
import time
import warnings
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import meshcat
import meshcat.geometry as mg
import meshcat.transformations as tf
import numpy as np
import pinocchio as pin
from meshcat.animation import Animation
from pinocchio.visualize import MeshcatVisualizer

from ._signals import Stop, cleanup_on_signals
from .exceptions import BiofishError, InvalidParameterError


class ViewerError(BiofishError, RuntimeError):
    """The meshcat server could not be started (e.g. a busy port)."""


#: Addresses that only this machine can reach.
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")


def check_port(port) -> int | None:
    """Return ``port`` as a TCP port number in 1..65535 (None stays None).

    Raises:
        InvalidParameterError: not an integer in 1..65535.
    """
    if port is None:
        return None
    if isinstance(port, bool) or not isinstance(port, (int, np.integer)) or not 1 <= port <= 65535:
        raise InvalidParameterError("port", port, "an integer TCP port in 1..65535")
    return int(port)


def is_loopback(host: str) -> bool:
    """True when ``host`` is a loopback address (127.0.0.0/8, ::1 or localhost)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class MeshcatServer:
    """A meshcat server subprocess, bound to loopback unless told otherwise.

    Both its ZMQ socket and its web server listen on ``host`` only.  The process
    is stopped by :meth:`close`, at interpreter exit, and by itself when the
    Python process that started it is gone (even after SIGKILL).

    Args:
        port: web port to serve on; None takes the first free port from 7000.
        host: address to bind (default ``127.0.0.1``).  A non-loopback address
            exposes the viewer to the network and gives a :class:`UserWarning`.
        timeout: how long to wait for the server to start [s].

    Raises:
        InvalidParameterError: ``port`` is not in 1..65535.
        ViewerError: the port is busy or the server did not start.
    """

    def __init__(
        self, port: int | None = None, host: str = "127.0.0.1", timeout: float = 20.0
    ) -> None:
        port = check_port(port)
        if not isinstance(host, str) or not host:
            raise InvalidParameterError("host", host, "an IP address or host name")
        if not is_loopback(host):
            warnings.warn(
                f"the meshcat server binds {host}: the viewer is reachable from the network",
                UserWarning,
                stacklevel=2,
            )
        self.host = host
        args = [sys.executable, "-u", "-m", "biofish_pin._meshcat_server", "--host", host]
        args += ["--parent-pid", str(os.getpid())]
        if port is not None:
            args += ["--port", str(port)]
        self.proc = subprocess.Popen(
            args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True
        )
        self.zmq_url: str | None = None
        self.web_url: str = ""
        stdout, stderr = self.proc.stdout, self.proc.stderr
        if stdout is None or stderr is None:  # pragma: no cover - PIPE always gives both
            raise ViewerError("meshcat server started without pipes")
        t0 = time.monotonic()
        while not self.web_url:
            line = stdout.readline().decode().strip()
            if line.startswith("error:"):
                self.close()
                raise ViewerError(
                    line[len("error: ") :] + (f" (asked for port {port})" if port else "")
                )
            if line.startswith("zmq_url="):
                self.zmq_url = line.split("=", 1)[1]
            elif line.startswith("web_url="):
                self.web_url = line.split("=", 1)[1]
            elif self.proc.poll() is not None or time.monotonic() - t0 > timeout:
                err = stderr.read().decode()[-500:] if self.proc.poll() is not None else ""
                self.close()
                raise ViewerError(f"meshcat server did not start: {err or 'timeout'}")
        # drain the server's stderr (its per-connection log) so the pipe never fills up
        threading.Thread(target=stderr.read, daemon=True).start()
        atexit.register(self.close)

    @property
    def port(self) -> int:
        """The web port [-]."""
        return int(self.web_url.rstrip("/").split(":")[-1].split("/")[0])

    def alive(self) -> bool:
        """True while the server process runs."""
        return self.proc.poll() is None

    def close(self) -> None:
        """Stop the server process (idempotent)."""
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()


def _look_at_offset(length: float) -> np.ndarray:
    """Camera offset from the vehicle in the world frame [m]: behind-left-above, ~1.2 body lengths."""
    return length * np.array([-0.65, -0.9, 0.5])


class VehicleViewer:
    """meshcat viewer of the vehicle.

    Args:
        robot: the vehicle (:func:`biofish_pin.load`).
        port: web port (None: first free from 7000).
        host: address the server binds (loopback by default).
        zmq_url: connect to a running meshcat server instead of starting one.
        length: body length for camera framing [m] (default: the extent of the model's
            frames along the base's x axis at the neutral configuration).
        fin_frame: the frame where :meth:`animate` draws a ``fin_force`` (a fish-like
            vehicle's trailing edge, ``params.fin.frame``).
    """

    def __init__(
        self,
        robot,
        port: int | None = None,
        zmq_url: str | None = None,
        length=None,
        host: str = "127.0.0.1",
        fin_frame: str | None = None,
    ):
        self.server = None if zmq_url else MeshcatServer(port, host=host)
        url = zmq_url if self.server is None else self.server.zmq_url
        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints its URL on stdout
            self.vis = meshcat.Visualizer(zmq_url=url)
        self.robot = robot
        self.viz = MeshcatVisualizer(robot.model, robot.collision_model, robot.visual_model)
        self.viz.initViewer(viewer=self.vis)
        self.viz.loadViewerModel(rootNodeName="biofish")
        self.model = robot.model
        self.fin_frame = fin_frame
        if length is None:
            data = self.model.createData()
            pin.framesForwardKinematics(self.model, data, pin.neutral(self.model))
            xs = [f.translation[0] for f in data.oMf]
            length = max(xs) - min(xs) or 1.0
        self.length = float(length)
        self.vis["/Grid"].set_property("visible", True)
        self.vis["/Axes"].set_property("visible", False)
        # a neutral background, so the blue/orange fish stands out (and is easy to test for)
        self.vis["/Background"].set_property("top_color", [0.97, 0.97, 0.97])
        self.vis["/Background"].set_property("bottom_color", [0.78, 0.80, 0.82])
        self.viz.display(pin.neutral(self.model))
        self.set_camera(np.zeros(3))

    @property
    def url(self) -> str:
        """URL of the live viewer."""
        return self.vis.url()

    def set_camera(self, target, offset=None) -> None:
        """Point the camera at ``target`` [m] from ``target + offset`` (world frame, z up)."""
        off = _look_at_offset(self.length) if offset is None else np.asarray(offset, float)
        self.vis["/Cameras/default"].set_transform(tf.translation_matrix(np.asarray(target, float)))
        # the camera node is y-up: world (x, y, z) -> (x, z, -y)
        self.vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [off[0], off[2], -off[1]]
        )

    def show(self, q: np.ndarray) -> None:
        """Display configuration ``q``."""
        self.viz.display(q)

    def draw_path(self, name: str, points: np.ndarray, color: int = 0x00AA00, width: float = 2.0):
        """Draw a polyline through ``points`` ``(N, 3)`` [m] in the world frame."""
        geom = mg.PointsGeometry(np.asarray(points, float).T)
        self.vis[f"paths/{name}"].set_object(
            mg.Line(geom, mg.LineBasicMaterial(color=color, linewidth=width))
        )

    def _arrow(self) -> None:
        k = self.length
        shaft = mg.Box([1.0, 0.02 * k, 0.02 * k])
        self.vis["force/arrow"].set_object(shaft, mg.MeshLambertMaterial(color=0xFF2222))
        self.vis["force/arrow"].set_transform(tf.translation_matrix([0.5, 0, 0]))

    def _geometry_transforms(self, q: np.ndarray):
        """(node name, unscaled 4×4 placement) of each visual geometry at ``q``."""
        viz = self.viz
        pin.forwardKinematics(viz.model, viz.data, q)
        pin.updateGeometryPlacements(viz.model, viz.data, viz.visual_model, viz.visual_data)
        for gid, g in enumerate(viz.visual_model.geometryObjects):
            yield (
                viz.getViewerNodeName(g, pin.GeometryType.VISUAL),
                viz.visual_data.oMg[gid].homogeneous,
            )

    def animate(
        self,
        result,
        *,
        fps: float = 30.0,
        speed: float = 1.0,
        follow: bool = True,
        paths: bool = True,
        fin_force: np.ndarray | None = None,
        force_scale: float | None = None,
        repetitions: int = 1000,
        play: bool = True,
    ) -> int:
        """Load a meshcat animation of ``result`` that starts playing by itself.

        Args:
            result: a :class:`~biofish_pin.sim.simulator.SimulationResult` (or any
                object with ``t`` ``(N,)`` and ``q`` ``(N, nq)``).
            fps: animation frame rate [1/s].
            speed: playback speed (1: real time, 2: twice as fast).
            follow: the view follows the base (the scene is shifted so the base stays
                at the origin the camera looks at; the grid stays fixed and shows the motion).
            paths: draw the reference (green) and travelled (red) base paths.
            fin_force: optional Lighthill force at the trailing edge per sample,
                ``(N, 3)`` world frame [N], drawn as an arrow.
            force_scale: arrow length per newton [m/N] (default: 0.3 body lengths at the peak).
            play: start playing at once (False: the scene shows the first sample until
                the user presses play).

        Returns:
            The number of animation frames.
        """
        t, qs = np.asarray(result.t), np.asarray(result.q)
        step = max(1, int(round(speed / (fps * (t[1] - t[0]))))) if len(t) > 1 else 1
        idx = np.arange(0, len(t), step)
        data = self.model.createData()
        base = np.array([self._base_position(data, q) for q in qs[idx]])
        if paths:
            self.draw_path("travelled", base, color=0xCC2222)
            if getattr(result, "q_ref", None) is not None:
                ref = np.array(
                    [self._base_position(data, q) for q in np.asarray(result.q_ref)[idx]]
                )
                self.draw_path("reference", ref, color=0x22AA22)
        scale = 0.0
        if fin_force is not None:
            self._arrow()
            peak = float(np.linalg.norm(fin_force, axis=1).max()) or 1.0
            scale = force_scale or 0.3 * self.length / peak
        anim = Animation(default_framerate=fps)
        if fin_force is not None and self.fin_frame is None:
            raise ViewerError("fin_force needs the viewer's fin_frame (the frame to draw it at)")
        fid = self.model.getFrameId(self.fin_frame) if fin_force is not None else 0
        for frame_no, i in enumerate(idx):
            with anim.at_frame(self.vis, frame_no) as frame:
                for name, T in self._geometry_transforms(qs[i]):
                    frame[name].set_transform(T)
                if follow:
                    # keep the base at the origin, where the camera (and its orbit
                    # controls) look: moving the camera node alone would leave the orbit
                    # target behind, and the vehicle would drift out of the frame
                    frame["/meshcat"].set_transform(tf.translation_matrix(-base[frame_no]))
                if fin_force is not None:
                    pin.framesForwardKinematics(self.model, data, qs[i])
                    F = fin_force[i]
                    n = float(np.linalg.norm(F))
                    R = _rotation_x_to(F / n if n > 0 else np.array([1.0, 0, 0]))
                    T = np.eye(4)
                    T[:3, :3], T[:3, 3] = R, data.oMf[fid].translation
                    frame["force"].set_transform(T)
                    frame["force"].set_property("scale", "vector3", [max(n * scale, 1e-6), 1, 1])
        self.viz.display(qs[0])
        self.vis.set_animation(anim, play=play, repetitions=repetitions)
        return len(idx)

    def _base_position(self, data, q) -> np.ndarray:
        """World position of the base frame (joint 1: the free-flyer or the composite root) [m]."""
        pin.forwardKinematics(self.model, data, q)
        return data.oMi[1].translation.copy()

    def static_html(self) -> str:
        """A self-contained HTML page of the current scene and animation (opens offline)."""
        return self.vis.static_html()

    def save_html(self, path: str | Path) -> Path:
        """Write :meth:`static_html` to ``path``."""
        path = Path(path)
        path.write_text(self.static_html())
        return path

    def jupyter_cell(self, height: int = 400):
        """The live viewer as a notebook cell output."""
        return self.vis.jupyter_cell(height=height)

    def play(self, result, speed: float = 1.0, fps: float = 30.0) -> None:
        """Replay ``result`` in the live viewer in (``speed`` ×) real time, blocking."""
        t, qs = np.asarray(result.t), np.asarray(result.q)
        step = max(1, int(round(speed / (fps * (t[1] - t[0])))))
        for i in range(0, len(t), step):
            t0 = time.perf_counter()
            self.viz.display(qs[i])
            time.sleep(max(0.0, 1.0 / fps - (time.perf_counter() - t0)))

    def close(self) -> None:
        """Stop the server started by this viewer."""
        if self.server is not None:
            self.server.close()

    def __enter__(self) -> VehicleViewer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _rotation_x_to(d: np.ndarray) -> np.ndarray:
    """A rotation taking the x axis to the unit vector ``d``."""
    x = np.array([1.0, 0.0, 0.0])
    return pin.Quaternion.FromTwoVectors(x, d).toRotationMatrix()


def fin_forces(setup, result) -> np.ndarray:
    """Lighthill force at the trailing edge along a run of a scenario, ``(N, 3)`` world [N]."""
    from .hydro import LighthillThrust

    lh = setup.plant.water[LighthillThrust]
    ctx = setup.plant.fluid
    out = np.zeros((len(result.t), 3))
    for i in range(len(result.t)):
        ctx.update(result.q[i], result.v[i], result.t[i])
        out[i] = lh.tip_force(ctx, result.a[i])
    return out


class ReplayFileError(ViewerError):
    """A saved run cannot be replayed (missing arrays, wrong shapes, non-finite values, ...)."""

    def __init__(self, path, reason: str) -> None:
        self.path = path
        super().__init__(f"cannot replay {str(path)!r}: {reason}")


@dataclass
class Replay:
    """A saved run read back from ``.npz`` for the viewer.

    Attributes:
        t: sample times [s], ``(N,)``.
        q: configurations, ``(N, nq)``.
        q_ref: reference configurations ``(N, nq)`` or None.
        vehicle, root: what the file says it was simulated on (None when it does not say).
    """

    t: np.ndarray
    q: np.ndarray
    q_ref: np.ndarray | None = None
    vehicle: str | None = None
    root: str | None = None


def _text_field(data, name: str) -> str | None:
    if name not in data.files:
        return None
    value = data[name]
    return str(value.item()) if value.ndim == 0 else None


#: Largest array of a replay file, uncompressed [bytes] (a long run's log is far smaller).
MAX_REPLAY_BYTES = 2 << 30


def _check_replay_arrays(path: Path) -> None:
    """Read the headers of ``t``, ``q`` and ``q_ref`` (never their data): real numbers, and
    no more than :data:`MAX_REPLAY_BYTES` each, as declared by the zip and by the array."""
    try:
        with zipfile.ZipFile(path) as z:
            for name in ("t", "q", "q_ref"):
                try:
                    info = z.getinfo(f"{name}.npy")
                except KeyError:
                    continue
                if info.file_size > MAX_REPLAY_BYTES:
                    raise ReplayFileError(
                        path,
                        f"{name} would unpack to {info.file_size} bytes (> {MAX_REPLAY_BYTES})",
                    )
                with z.open(info) as f:
                    fmt = np.lib.format
                    major, _minor = fmt.read_magic(f)
                    read = fmt.read_array_header_1_0 if major == 1 else fmt.read_array_header_2_0
                    shape, _, dtype = read(f)
                if dtype.kind not in "fiu":
                    raise ReplayFileError(
                        path, f"{name} holds {dtype} values, expected real numbers"
                    )
                size = int(np.prod(shape, dtype=object)) * dtype.itemsize
                if size > MAX_REPLAY_BYTES:
                    raise ReplayFileError(
                        path, f"{name} declares shape {shape}: {size} bytes (> {MAX_REPLAY_BYTES})"
                    )
    except ReplayFileError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error):
        return  # np.load says what is wrong with a file that is no archive


def load_replay(path: str | Path) -> Replay:
    """Read and check a saved run (``tde.npz``, ``ctc_pd.npz`` or any file with ``t`` and ``q``).

    Raises:
        ReplayFileError: the file is missing, not an ``.npz``, lacks ``t`` or ``q``,
            has arrays of the wrong rank, of different lengths, empty or non-finite.
    """
    path = Path(path)
    if not path.is_file():
        raise ReplayFileError(path, "no such file")
    _check_replay_arrays(path)
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
        raise ReplayFileError(path, f"not a NumPy .npz file ({err})") from None
    if not hasattr(data, "files"):
        raise ReplayFileError(path, "a single array, expected an .npz archive with t and q")
    with data:
        missing = [n for n in ("t", "q") if n not in data.files]
        if missing:
            raise ReplayFileError(path, f"missing array(s) {missing}; it holds {data.files}")
        try:
            t, q = np.asarray(data["t"], dtype=float), np.asarray(data["q"], dtype=float)
            q_ref = np.asarray(data["q_ref"], dtype=float) if "q_ref" in data.files else None
        except (TypeError, ValueError) as err:
            raise ReplayFileError(path, f"non-numeric t, q or q_ref ({err})") from None
        except (OSError, EOFError, zipfile.BadZipFile, zlib.error) as err:
            raise ReplayFileError(path, f"a damaged .npz archive ({err})") from None
        vehicle, root = _text_field(data, "vehicle"), _text_field(data, "root")
    if t.ndim != 1 or q.ndim != 2:
        raise ReplayFileError(path, f"t must be (N,) and q (N, nq); got {t.shape} and {q.shape}")
    if len(t) == 0:
        raise ReplayFileError(path, "no samples")
    if len(t) != len(q):
        raise ReplayFileError(path, f"t has {len(t)} samples but q has {len(q)}")
    if q_ref is not None and q_ref.shape != q.shape:
        raise ReplayFileError(path, f"q_ref has shape {q_ref.shape}, q has {q.shape}")
    for name, arr in (("t", t), ("q", q), ("q_ref", q_ref)):
        if arr is not None and not np.isfinite(arr).all():
            bad = int(np.argmax(~np.isfinite(arr).reshape(len(arr), -1).all(axis=1)))
            raise ReplayFileError(path, f"{name} is not finite (first at sample {bad})")
    if len(t) > 1 and not (np.diff(t) > 0).all():
        raise ReplayFileError(path, "t is not strictly increasing")
    return Replay(t, q, q_ref, vehicle, root)


def _check_writable_file(path: Path, what: str) -> None:
    """Refuse an output file path that cannot be written, before any work is done."""
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise InvalidParameterError(what, str(path), "a file path, not a directory")
    if not parent.is_dir():
        raise InvalidParameterError(
            what, str(path), f"a path in an existing folder ({parent} is not one)"
        )
    if not os.access(parent, os.W_OK):
        raise InvalidParameterError(
            what, str(path), f"a path in a writable folder ({parent} is not)"
        )


def view_command(args) -> int:
    """``biofish view``: run or load a trajectory, serve it, and/or write an HTML replay.

    Exit codes: 0 after Ctrl-C or with ``--no-serve``; 128 + signal number after
    SIGTERM/SIGHUP (the server is stopped first); 1 when the meshcat server dies.
    Every input (port, host, output path, replay file) is checked before simulating.
    """
    from .tasks.paper.scenario import PaperScenario, build

    if args.no_serve and not args.html:
        raise ViewerError("--no-serve needs --html FILE (nothing would be shown)")
    port = check_port(args.port)
    html = Path(args.html) if args.html else None
    if html is not None:
        _check_writable_file(html, "--html")
    replay = load_replay(args.from_npz) if args.from_npz else None
    vehicle = args.vehicle
    root = "euler"
    if replay is not None:
        if replay.vehicle is not None:
            if vehicle is not None and vehicle != replay.vehicle:
                raise ReplayFileError(
                    args.from_npz,
                    f"it is a run of the {replay.vehicle} vehicle, not of --vehicle {vehicle}",
                )
            vehicle = replay.vehicle
        root = replay.root or root
    vehicle = vehicle or "paper-scale"
    scenario = PaperScenario(vehicle=vehicle, root=root, duration=args.duration)
    with cleanup_on_signals():
        try:
            return _serve(args, scenario, build(scenario), replay, port, html)
        except Stop as stop:
            print(f"biofish view: stopped by {stop}", file=sys.stderr)
            return 128 + stop.signum


def _serve(args, scenario, setup, replay, port, html) -> int:
    from .tasks.paper.scenario import controller_name

    force = None
    if replay is not None:
        if replay.q.shape[1] != setup.robot.model.nq:
            raise ReplayFileError(
                args.from_npz,
                f"q has nq={replay.q.shape[1]}, the {scenario.vehicle} vehicle "
                f"({scenario.root} root) has nq={setup.robot.model.nq}",
            )
        result = replay
    else:
        name = controller_name(args.controller)
        print(
            f"simulating {scenario.duration:g} s of {name} on the {scenario.vehicle} vehicle ...",
            file=sys.stderr,
        )
        result = setup.simulator(name).run(setup.q0, setup.v0, scenario.duration)
        force = fin_forces(setup, result)
    from .hydro import LighthillThrust

    fins = [
        m
        for m in (setup.plant.water.models() if setup.plant.water else [])
        if isinstance(m, LighthillThrust)
    ]
    fin = fins[0].fin if fins else None
    viewer = VehicleViewer(
        setup.robot,
        port=port,
        length=scenario.length,
        host=args.host,
        fin_frame=None if fin is None else fin.frame,
    )
    try:
        frames = viewer.animate(result, fps=args.fps, fin_force=force)
        if html is not None:
            out = viewer.save_html(html)
            print(
                f"wrote {out} ({frames} frames, {out.stat().st_size / 1e6:.1f} MB)", file=sys.stderr
            )
        if args.no_serve:
            return 0
        print(viewer.url, flush=True)
        print(f"serving headless on {args.host}; Ctrl-C to stop", file=sys.stderr, flush=True)
        server = viewer.server
        if server is None:  # pragma: no cover - view_command always starts its own server
            return 0
        while server.alive():
            time.sleep(0.2)
        code = server.proc.returncode
        print(f"biofish view: the meshcat server exited (code {code})", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 0
    finally:
        viewer.close()
