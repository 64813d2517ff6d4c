r"""meshcat visualisation of the fish, served headless, and offline HTML replays.

Built on :class:`pinocchio.visualize.MeshcatVisualizer` (which loads the visual
model); this module adds what a swimming-fish replay needs:

* a meshcat server bound to 127.0.0.1 in a subprocess (no ``open=True``,
  nothing needing ``$DISPLAY``; meshcat serves its own JavaScript), on a chosen
  web port (busy: :class:`ViewerError`) or the next free one;
* :meth:`FishViewer.animate`: a meshcat animation of a
  :class:`~biofish_pin.simulation.SimulationResult` (real time or faster) that
  starts playing by itself, with the camera framing and following the fish,
  the reference and travelled paths as lines, and optionally the Lighthill
  force at the fin as an arrow;
* :meth:`FishViewer.static_html`: a self-contained HTML replay that opens offline;
* :meth:`FishViewer.jupyter_cell`: the viewer embedded in a notebook.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import meshcat
import meshcat.geometry as mg
import meshcat.transformations as tf
import numpy as np
import pinocchio as pin
from meshcat.animation import Animation
from pinocchio.visualize import MeshcatVisualizer

from .exceptions import BiofishError


class ViewerError(BiofishError, RuntimeError):
    """The meshcat server could not be started (e.g. a busy port)."""


class MeshcatServer:
    """A meshcat server subprocess on 127.0.0.1.

    Args:
        port: web port to serve on; None takes the first free port from 7000.

    Raises:
        ViewerError: the port is busy or the server did not start.
    """

    def __init__(self, port: int | None = None, timeout: float = 20.0) -> None:
        args = [sys.executable, "-u", "-m", "biofish_pin._meshcat_server"]
        if port is not None:
            args += ["--port", str(port)]
        self.proc = subprocess.Popen(
            args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True
        )
        self.zmq_url = self.web_url = None
        t0 = time.monotonic()
        while self.web_url is None:
            line = self.proc.stdout.readline().decode().strip()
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
                err = (
                    self.proc.stderr.read().decode()[-500:] if self.proc.poll() is not None else ""
                )
                self.close()
                raise ViewerError(f"meshcat server did not start: {err or 'timeout'}")
        atexit.register(self.close)

    @property
    def port(self) -> int:
        """The web port [-]."""
        return int(self.web_url.rstrip("/").split(":")[-1].split("/")[0])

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
    """Camera offset from the fish in the world frame [m]: behind-left-above, ~1.5 body lengths."""
    return length * np.array([-0.8, -1.1, 0.6])


class FishViewer:
    """meshcat viewer of the fish.

    Args:
        robot: the fish (:func:`biofish_pin.load`).
        port: web port (None: first free from 7000).
        zmq_url: connect to a running meshcat server instead of starting one.
        length: body length for camera framing [m] (default: from the model).
    """

    def __init__(self, robot, port: int | None = None, zmq_url: str | None = None, length=None):
        self.server = None if zmq_url else MeshcatServer(port)
        with contextlib.redirect_stdout(sys.stderr):  # meshcat prints its URL on stdout
            self.vis = meshcat.Visualizer(zmq_url=zmq_url or self.server.zmq_url)
        self.robot = robot
        self.viz = MeshcatVisualizer(robot.model, robot.collision_model, robot.visual_model)
        self.viz.initViewer(viewer=self.vis)
        self.viz.loadViewerModel(rootNodeName="biofish")
        self.model = robot.model
        if length is None:
            from .scenario import tail_stations

            length = tail_stations(robot)[2]  # nose to trailing edge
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
    ) -> int:
        """Load a meshcat animation of ``result`` that starts playing by itself.

        Args:
            result: a :class:`~biofish_pin.simulation.SimulationResult` (or any
                object with ``t`` ``(N,)`` and ``q`` ``(N, nq)``).
            fps: animation frame rate [1/s].
            speed: playback speed (1: real time, 2: twice as fast).
            follow: the camera follows the head.
            paths: draw the reference (green) and travelled (red) head paths.
            fin_force: optional Lighthill force at the trailing edge per sample,
                ``(N, 3)`` world frame [N], drawn as an arrow.
            force_scale: arrow length per newton [m/N] (default: 0.3 body lengths at the peak).

        Returns:
            The number of animation frames.
        """
        t, qs = np.asarray(result.t), np.asarray(result.q)
        step = max(1, int(round(speed / (fps * (t[1] - t[0]))))) if len(t) > 1 else 1
        idx = np.arange(0, len(t), step)
        data = self.model.createData()
        head = np.array([self._head_position(data, q) for q in qs[idx]])
        if paths:
            self.draw_path("travelled", head, color=0xCC2222)
            if getattr(result, "q_ref", None) is not None:
                ref = np.array(
                    [self._head_position(data, q) for q in np.asarray(result.q_ref)[idx]]
                )
                self.draw_path("reference", ref, color=0x22AA22)
        if fin_force is not None:
            self._arrow()
            peak = float(np.linalg.norm(fin_force, axis=1).max()) or 1.0
            force_scale = force_scale or 0.3 * self.length / peak
        anim = Animation(default_framerate=fps)
        fid = self.model.getFrameId("trailing_edge")
        for frame_no, i in enumerate(idx):
            with anim.at_frame(self.vis, frame_no) as frame:
                for name, T in self._geometry_transforms(qs[i]):
                    frame[name].set_transform(T)
                if follow:
                    frame["/Cameras/default"].set_transform(tf.translation_matrix(head[frame_no]))
                if fin_force is not None:
                    pin.framesForwardKinematics(self.model, data, qs[i])
                    F = fin_force[i]
                    n = float(np.linalg.norm(F))
                    R = _rotation_x_to(F / n if n > 0 else np.array([1.0, 0, 0]))
                    T = np.eye(4)
                    T[:3, :3], T[:3, 3] = R, data.oMf[fid].translation
                    frame["force"].set_transform(T)
                    frame["force"].set_property(
                        "scale", "vector3", [max(n * force_scale, 1e-6), 1, 1]
                    )
        self.viz.display(qs[0])
        self.vis.set_animation(anim, play=True, repetitions=repetitions)
        return len(idx)

    def _head_position(self, data, q) -> np.ndarray:
        """World position of the head frame (joint 1: the free-flyer or the composite root) [m]."""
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

    def __enter__(self) -> FishViewer:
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
    ctx = setup.plant.ctx
    out = np.zeros((len(result.t), 3))
    for i in range(len(result.t)):
        ctx.update(result.q[i], result.v[i], result.t[i])
        out[i] = lh.tip_force(ctx, result.a[i])
    return out


class _Replay:
    """Minimal result-like object for a saved ``.npz`` (``t``, ``q``, ``q_ref``)."""

    def __init__(self, path: Path) -> None:
        with np.load(path) as data:
            self.t = data["t"]
            self.q = data["q"]
            self.q_ref = data["q_ref"] if "q_ref" in data.files else None


def view_command(args) -> int:
    """``biofish view``: run or load a trajectory, serve it, and/or write an HTML replay."""
    from .scenario import PaperScenario, build

    if args.no_serve and not args.html:
        raise ViewerError("--no-serve needs --html FILE (nothing would be shown)")
    scenario = PaperScenario(vehicle=args.vehicle, duration=args.duration)
    setup = build(scenario)
    force = None
    if args.from_npz:
        path = Path(args.from_npz)
        if not path.is_file():
            raise ViewerError(f"no such result file: {path}")
        result = _Replay(path)
        if result.q.shape[1] != setup.robot.model.nq:
            raise ViewerError(
                f"{path} holds nq={result.q.shape[1]}, the {args.vehicle} scenario needs nq={setup.robot.model.nq}"
            )
    else:
        name = args.controller.replace("-", "_")
        print(
            f"simulating {scenario.duration:g} s of {name} on the {scenario.vehicle} fish ...",
            file=sys.stderr,
        )
        result = setup.simulator(name).run(setup.q0, setup.v0, scenario.duration)
        force = fin_forces(setup, result)
    viewer = FishViewer(setup.robot, port=args.port, length=scenario.length)
    try:
        frames = viewer.animate(result, fps=args.fps, fin_force=force)
        if args.html:
            out = viewer.save_html(args.html)
            print(
                f"wrote {out} ({frames} frames, {out.stat().st_size / 1e6:.1f} MB)", file=sys.stderr
            )
        if args.no_serve:
            return 0
        print(viewer.url, flush=True)
        print("serving headless on 127.0.0.1; Ctrl-C to stop", file=sys.stderr, flush=True)
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        return 0
    finally:
        viewer.close()
