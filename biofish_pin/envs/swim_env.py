r"""A Gymnasium environment: swim along a path with the tail (base unactuated).

Each environment step holds an action for ``action_period`` [s] (100 control steps of 1 ms by
default) of the same closed loop as :mod:`biofish_pin.tasks.swim.scenario`: the CPG, joint-level TDE
on the tail joints, the passive base, the full water model.

* **Observation** (``float32``, 8 + 2N for N tail joints; 12 for the fish): body-frame linear velocity (3) [m/s] and angular velocity
  (3) [rad/s] of the base, heading error :math:`\mathrm{wrap}(\chi_p - \psi)` [rad] to the
  path tangent, cross-track error :math:`e` [body lengths], tail angles (N, one per tail joint) [rad] and tail
  rates (N) [rad/s].  The heading error is bounded, within :math:`[-\pi, \pi]`; the others
  have no physical bound. The cross-track error ends the episode beyond 5 L, but it is
  observed before the check.
* **Action**: ``action="gait"`` (default) the three CPG commands, frequency [Hz], trailing-edge
  amplitude [m] and bias [rad] (clipped into the joint limits); ``action="torque"`` the two
  tail torques [N·m] within the URDF efforts, held over the step (the CPG and TDE are then
  not used).  With ``normalize_actions=True`` (default) the action space is :math:`[-1, 1]`
  per component, mapped affinely onto the physical box ``physical_action_space``:
  :math:`a_{phys} = lo + (a + 1)(hi - lo)/2`.  For the gait on the vehicle: −1…1 is 0.6…3 Hz,
  0…0.95 of the largest trailing-edge amplitude and −0.5…0.5 rad of bias, so the zero action
  is a mid-range straight swim (1.8 Hz, half amplitude).  For torques: −1…1 is ± the effort
  limit.  ``normalize_actions=False`` takes physical units.
* **Rendering**: ``render_mode="rgb_array"``: a top view (world x, y) of the path, the base's
  trail since the reset and the vehicle's body line, as an ``(H, W, 3)`` ``uint8`` image.  No
  ``"human"`` mode: the environments run headless; ``biofish view`` replays a saved run in a
  browser.
* **Reward**: progress along the path over the step in body lengths, minus
  :math:`(e/L)^2\,\Delta t` and minus ``energy_weight`` times the tail's mechanical work over
  the step [J] (no regeneration): swim along the path, close to it, cheaply.
* **Termination**: the run diverges or :math:`|e| > 5 L`; **truncation** after
  ``episode_seconds``.

**Pickling**: an environment cannot be pickled. It holds Pinocchio models and data and a
compiled session, none of which pickle. To run environments in worker processes, hand the
workers a way to build them: ``gymnasium.make_vec("biofish_pin.envs:biofish/Swim-v0", ...,
vectorization_mode="async")`` or SB3's ``make_vec_env`` with the id, not an instance.
``pickle.dumps(env)`` raises a ``TypeError`` that says so.

``reset(seed=)`` draws the start (a lateral offset within ±0.5 L and a heading within
±0.3 rad) from the environment's generator: the same seed gives the same episode.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pinocchio as pin
from gymnasium import spaces

from .._validation import check_positive
from ..exceptions import BackendError, InvalidParameterError, ResetNeeded
from ..guidance.planar import wrap
from ..integrators import get_integrator
from ..references.trajectories import ReferenceSample
from ..result import RunStatus
from ..sim.backends import compiled
from ..tasks.swim.cpg import GaitCommand
from ..tasks.swim.scenario import (
    SwimScenario,
    build_swim,
    fin_positions,
    heading,
    tail_segment,
)

ACTIONS = ("gait", "torque")
#: Longest action period [s] (the step's reference segment is held in memory).
MAX_ACTION_PERIOD = 60.0


def top_view(env: SwimEnv, size: tuple[int, int] = (400, 400)) -> np.ndarray:
    """The rgb_array frame of ``env``: path (green), base trail (blue), body line (black)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(size[0] / 100, size[1] / 100), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0.08, 0.08, 0.9, 0.9))
    path, L = env.setup.path, env.L
    trail = np.array(env.trail)
    here = trail[-1]
    span = max(6.0 * L, float(np.ptp(trail, axis=0).max()) + 4.0 * L)
    if path.period is not None:
        ss = np.linspace(0.0, path.period, 400)
    else:
        s0 = env.s_path
        ss = np.linspace(s0 - span, s0 + span, 200)
    pts = np.array([path.point(x) for x in ss])
    ax.plot(pts[:, 0], pts[:, 1], color="tab:green", lw=1.5)
    ax.plot(trail[:, 0], trail[:, 1], color="tab:blue", lw=1.0)
    body = fin_positions(env.setup.robot.model, env.q[None, :], env.setup.fin_frame)[0, :2]
    ax.plot([here[0], body[0]], [here[1], body[1]], color="black", lw=3)
    ax.plot(*here, "o", color="black", ms=4)
    centre = 0.5 * (trail.min(axis=0) + trail.max(axis=0))
    half = 0.5 * span
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]", fontsize=7)
    ax.tick_params(labelsize=6)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()


def real_array(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` as a float array of ``shape``; real numbers only (not bool, complex, text,
    a dict or objects), else an :class:`InvalidParameterError` naming what came."""
    raw = None if isinstance(value, (str, bytes, dict)) else np.asarray(value)
    if raw is None or raw.dtype.kind not in "iuf" or raw.shape != shape:
        got = "" if raw is None else f" (shape {raw.shape}, dtype {raw.dtype})"
        raise InvalidParameterError(name, repr(value)[:60] + got, f"a real array of shape {shape}")
    return raw.astype(float)


def check_seed(name: str, seed: Any) -> int | None:
    """A reset seed: None or an integer >= 0."""
    if seed is None:
        return None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidParameterError(name, seed, "None or an integer >= 0")
    return int(seed)


class SwimEnv(gym.Env):
    """See the module docstring.

    Args:
        path: a registered reference path (``bf.paths.names()``: ``"line"``,
            ``"circle"``, ``"lemniscate"``, plug-ins).
        action: ``"gait"`` or ``"torque"``.
        vehicle: ``"fish"`` or ``"paper-scale"``.
        episode_seconds: episode length [s].
        action_period: how long an action is held [s].
        energy_weight: weight of the tail work in the reward [1/J].
        controller: the registered joint-level law that tracks the gait (``"gait"`` actions;
            ``bf.controllers.names()``).
        normalize_actions: actions in :math:`[-1, 1]` (module docstring), else physical.
        render_mode: None or ``"rgb_array"``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}  # noqa: RUF012

    def __init__(
        self,
        path: str = "line",
        action: str = "gait",
        vehicle: str = "fish",
        episode_seconds: float = 20.0,
        action_period: float = 0.1,
        energy_weight: float = 0.1,
        controller: str = "tde",
        normalize_actions: bool = True,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise InvalidParameterError(
                "render_mode",
                render_mode,
                f"None or one of {self.metadata['render_modes']} (the environments run "
                "headless: no 'human' window; biofish view replays a saved run)",
            )
        if not isinstance(normalize_actions, bool):
            raise InvalidParameterError("normalize_actions", normalize_actions, "True or False")
        self.render_mode = render_mode
        self.normalize_actions = normalize_actions
        if action not in ACTIONS:
            raise InvalidParameterError("action", action, f"one of {ACTIONS}")
        episode_seconds = check_positive("episode_seconds", episode_seconds)
        action_period = check_positive("action_period", action_period)
        energy_weight = check_positive("energy_weight", energy_weight, allow_zero=True)
        if action_period > min(episode_seconds, MAX_ACTION_PERIOD):
            raise InvalidParameterError(
                "action_period",
                action_period,
                f"at most the episode ({episode_seconds:g} s) and {MAX_ACTION_PERIOD:g} s",
            )
        self.scenario = SwimScenario(
            path=path, vehicle=vehicle, duration=episode_seconds, controller=controller
        )
        self.setup = build_swim(self.scenario)
        s = self.scenario
        if not action_period >= s.dt_control or not math.isfinite(action_period):
            raise InvalidParameterError("action_period", action_period, f">= {s.dt_control:g} s")
        self.action_mode = action
        self.n_inner = max(1, round(action_period / s.dt_control))
        self.dt = self.n_inner * s.dt_control
        self.max_steps = max(1, round(episode_seconds / self.dt))
        self.energy_weight = float(energy_weight)
        self.L = s.length
        self._step_fn = get_integrator("semi_implicit")
        cpg = self.setup.cpg
        lim = self.setup.actuator.limits[self.setup.tail]
        a_max = 0.95 * cpg.max_amplitude(0.0)
        if action == "gait":
            lo, hi = s.frequency_range
            self.physical_action_space = spaces.Box(
                np.array([lo, 0.0, -s.bias_max], np.float32),
                np.array([hi, a_max, s.bias_max], np.float32),
                dtype=np.float32,
            )
        else:
            self.physical_action_space = spaces.Box(
                -lim.astype(np.float32), lim.astype(np.float32), dtype=np.float32
            )
        n_act = self.physical_action_space.shape[0]
        self.action_space = (
            spaces.Box(-1.0, 1.0, shape=(n_act,), dtype=np.float32)
            if normalize_actions
            else self.physical_action_space
        )
        n_tail = len(self.setup.tail)
        high = np.full(8 + 2 * n_tail, np.inf, np.float32)
        high[6] = np.float32(np.pi)  # the heading error is wrapped into [-pi, pi]
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self._model = self.setup.robot.model
        self.controller = self.setup.controller()  # the scenario's joint law (registry name)
        self.session: compiled.Session | None = None  # the compiled loop of an episode
        self.log: compiled.SegmentLog | None = None  # its step's log, reused from step to step
        self.s_path: float = 0.0  # path parameter of the closest point
        self.e = 0.0  # cross-track error [m]
        self.needs_reset = True  # before the first reset, after an episode's end, closed
        self.closed = False

    # ---------------------------------------------------------------- helpers
    def _obs(self) -> np.ndarray:
        q, v = self.q, self.v
        psi = heading(q)
        pp = self.setup.path.closest(q[:2], self.s_path)
        self.s_path, self.e = pp.s, pp.e
        n = len(self.setup.tail)
        obs = np.empty(8 + 2 * n, np.float32)
        obs[:6], obs[6], obs[7] = v[:6], wrap(pp.chi - psi), pp.e / self.L
        obs[8 : 8 + n], obs[8 + n :] = q[7 : 7 + n], v[6 : 6 + n]
        return obs

    def _arc(self, s0: float, s1: float) -> float:
        path = self.setup.path
        if path.period is None:
            return s1 - s0
        ss = np.linspace(s0, s1, 9)
        pts = np.array([path.point(x) for x in ss])
        d = np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1))
        return float(math.copysign(d, s1 - s0))

    # ---------------------------------------------------------------- gym API
    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict]:
        """Start an episode: the start pose drawn from the environment's generator (seeded by
        ``seed``, an integer >= 0); returns ``(obs, info)``.  The environment takes no
        ``options`` (None or an empty dict; anything else is a typed error, never ignored)."""
        if options is not None and (not isinstance(options, dict) or options):
            raise InvalidParameterError("options", options, "None or {} (Swim-v0 takes none)")
        super().reset(seed=check_seed("seed", seed))
        L = self.L
        q = pin.neutral(self._model)
        start = self.setup.path.point(0.0)
        q[:2] = start + np.array([0.0, self.np_random.uniform(-0.5, 0.5) * L])
        yaw = self.np_random.uniform(-0.3, 0.3)
        t = self.setup.path.tangent(0.0)
        yaw += math.atan2(t[1], t[0])
        q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(0.0, 0.0, yaw)).coeffs()
        self.q, self.v = q, np.zeros(self._model.nv)
        self.t, self.k = 0.0, 0
        self.s_path = 0.0
        self.setup.cpg.reset(GaitCommand(self.setup.gait.frequency, 0.0, 0.0))
        self.controller.reset()
        self.setup.actuator.reset()
        if self.session is not None:
            self.session.close()
        self.session = self._open_session()
        self.needs_reset = self.closed = False
        self.trail = [self.q[:2].copy()]
        return self._obs(), {"cross_track_m": self.e}

    def render(self) -> np.ndarray | None:
        """A top view of the path, the base's trail and the body line (``render_mode``
        ``"rgb_array"``: an ``(H, W, 3)`` ``uint8`` image; None without a render mode)."""
        if self.render_mode is None:
            return None
        if not hasattr(self, "q"):
            raise ResetNeeded("render() before reset(): there is no fish to draw yet")
        return top_view(self)

    def __reduce__(self) -> Any:
        raise TypeError(
            f"{type(self).__name__} cannot be pickled (it holds Pinocchio models and a compiled "
            "session): build it in the worker, e.g. gymnasium.make_vec("
            "'biofish_pin.envs:biofish/Swim-v0', vectorization_mode='async')"
        )

    def close(self) -> None:
        """Free the episode's compiled loop; :meth:`step` then needs a :meth:`reset`."""
        if self.session is not None:
            self.session.close()
            self.session = None
        self.needs_reset = self.closed = True
        super().close()

    def check_ready(self) -> None:
        """Raise :class:`~biofish_pin.exceptions.ResetNeeded` unless the episode is live."""
        if self.needs_reset:
            why = (
                "it is closed"
                if self.closed
                else "its episode ended"
                if hasattr(self, "q")
                else "it was never reset"
            )
            raise ResetNeeded(f"step() on an environment that needs reset() ({why})")

    def _open_session(self) -> compiled.Session | None:
        """A compiled session for the episode (gait actions with a compiled joint law), else
        None: the control steps of a step then run in Python."""
        if self.action_mode != "gait" or not compiled.available():
            return None
        if not compiled.has_compiled_controller(self.controller):
            return None
        sim = self.setup.simulator(self.controller)
        if not sim.uses_compiled():
            return None
        try:
            session = compiled.Session(sim, self.q, self.v)
        except BackendError:  # a law a session cannot hold (noise, a sensing stage): Python
            return None
        # the step's log, reused by every step (no tracking error: the env does not read it)
        self.log = compiled.SegmentLog(session, self.n_inner, error=False)
        return session

    def segment(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The joint references of the step's control steps (the CPG advances by them)."""
        s = self.scenario
        return tail_segment(self.setup.cpg, self.q, self.v, self.n_inner, s.dt_control)

    def advanced(self, status: RunStatus, s0: float) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Observation, reward, flags and info once the session has run a step's segment into
        :attr:`log` (``status``: the segment's, from :func:`biofish_pin.sim.backends.compiled.advance_into`;
        ``s0``: the path parameter before the step)."""
        assert self.session is not None
        self.q, self.v = self.session.state
        dt = self.scenario.dt_control
        self.t += self.n_inner * dt
        log = self.log  # rows: the state at the start of each step, the torque applied over it
        assert log is not None
        # the power of each step at its end velocity: the next row's v, the last at self.v
        tail = self.setup.tail
        work = (
            float(np.abs(log.tau[:-1, tail] * log.v[1:, tail]).sum())
            + float(np.abs(log.tau[-1, tail] * self.v[tail]).sum())
        ) * dt
        return self.outcome(s0, work, status.diverged)

    def command(self, action: Any) -> np.ndarray:
        """Check and clip an action; in gait mode, command the CPG with it."""
        shape = self.action_space.shape
        assert shape is not None  # a Box
        a = self.physical(real_array("action", action, shape))
        if self.action_mode == "gait":
            self.gait(a)
        return a

    def physical(self, a: np.ndarray) -> np.ndarray:
        """Real actions (any leading shape: one per environment of a vector environment) in
        the physical box: the affine map from :math:`[-1, 1]` when normalized, then
        clipped; an :class:`InvalidParameterError` for a non-finite one."""
        if not np.isfinite(a).all():
            raise InvalidParameterError("action", repr(a)[:60], "finite values")
        box = self.physical_action_space
        if self.normalize_actions:
            a = box.low + (np.clip(a, -1.0, 1.0) + 1.0) * 0.5 * (box.high - box.low)
        return np.clip(a, box.low, box.high)

    def gait(self, a: np.ndarray) -> None:
        """Command the CPG with a physical gait action (frequency [Hz], amplitude [m], bias
        [rad]); the amplitude is clipped into the joint limits at that bias."""
        cpg = self.setup.cpg
        amp = min(float(a[1]), 0.999 * cpg.max_amplitude(float(a[2])))
        cpg.command(GaitCommand(float(a[0]), amp, float(a[2])))

    def outcome(
        self, s0: float, work: float, diverged: bool
    ) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Observation, reward, flags and info after the step's control steps."""
        self.k += 1
        if diverged:
            self.needs_reset = True
            return np.zeros(12, np.float32), -100.0, True, False, {"diverged": True}
        obs = self._obs()
        self.trail.append(self.q[:2].copy())
        progress = self._arc(s0, self.s_path) / self.L
        reward = progress - (self.e / self.L) ** 2 * self.dt - self.energy_weight * work
        terminated = abs(self.e) > 5.0 * self.L
        truncated = self.k >= self.max_steps
        self.needs_reset = terminated or truncated
        info = {"cross_track_m": self.e, "tail_work_j": work, "progress_bl": progress}
        return obs, float(reward), bool(terminated), bool(truncated), info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Hold ``action`` for ``action_period`` [s]; returns ``(obs, reward, terminated,
        truncated, info)`` (module docstring).

        Raises:
            ResetNeeded: before :meth:`reset`, after the episode ended, or after :meth:`close`.
            InvalidParameterError: an action that is not a finite real array of the
                action space's shape.
        """
        self.check_ready()
        a = self.command(action)
        if self.session is not None and self.log is not None:  # on the compiled core
            s0 = self.s_path
            qr, vr, ar = self.segment()
            ((_, status),) = compiled.advance_into(
                [self.session], [qr], [vr], [ar], [self.t], [self.log], threads=1
            )
            return self.advanced(status, s0)
        s, setup = self.scenario, self.setup
        plant, act, model = setup.plant, setup.actuator, self._model
        s0, work = self.s_path, 0.0
        dtp = s.dt_control / s.plant_substeps
        terminated = False
        for _ in range(self.n_inner):
            if self.action_mode == "gait":
                qr, vr, ar = tail_segment(setup.cpg, self.q, self.v, 1, s.dt_control)
                ref = ReferenceSample(qr[0], vr[0], ar[0])
                cmd = self.controller.step(self.q, self.v, ref, self.t)
            else:
                cmd = np.zeros(model.nv)
                cmd[self.setup.tail] = a
            tau = act.step(cmd, dtp)
            if self.action_mode == "gait":
                self.controller.applied(tau)
            for _j in range(s.plant_substeps):
                self.q, self.v, _ = self._step_fn(
                    model, plant.dynamics, self.q, self.v, tau, self.t, dtp
                )
            work += (
                float(np.abs(tau[self.setup.tail] * self.v[self.setup.tail]).sum()) * s.dt_control
            )
            self.t += s.dt_control
            if (
                not (np.isfinite(self.q).all() and np.isfinite(self.v).all())
                or self.v @ self.v > 1e6
            ):
                terminated = True
                break
        return self.outcome(s0, work, terminated)
