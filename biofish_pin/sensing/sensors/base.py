r"""What a sensor is: a seeded sampler of the plant's true state, with rate, latency and errors.

Every sensor of :mod:`biofish_pin.sensing.sensors` reads the :class:`Truth` of the frame it is
mounted on (``mount=``: any frame of the vehicle, by default its base: pose, twist,
acceleration; frames stated per sensor) and the joints at each control step,
decides whether a sample is due (its ``rate``), corrupts the sample with its error model,
holds it for ``latency`` seconds and then delivers it.  Until the next delivery the last
reading is held (zero-order hold), as a driver would.

The error model of one channel (:class:`ErrorModel`), per component:

.. math::  y_k = Q\big(x_k + b_0 + b_k + \sigma\,w_k\big), \qquad
   b_{k+1} = b_k + \sigma_b\sqrt{\Delta t_s}\,w'_k, \qquad \sigma = N\sqrt{f_s},

with :math:`N` the white-noise density [unit/√Hz] (the datasheets' noise density, angle or
velocity random walk), :math:`f_s` the sample rate, :math:`b_0` a constant (turn-on) bias,
:math:`\sigma_b` the bias random walk [unit/(s·√Hz)], :math:`w, w'` standard normal draws
and :math:`Q` rounding to the quantisation step.  A sample is dropped with probability
``dropout`` (the reading is then not renewed).  Every draw comes from one generator per
sensor seeded by ``(seed, sensor index)``, drawn in blocks of :data:`DRAW_BLOCK` samples (a
block's dropout uniforms, then its normals, one row per sample: every white-noise draw of
the sample's channels in order, then every bias-walk draw; a dropped sample's row goes
unused), so runs are reproducible and both backends read the same numbers
(:meth:`Sensor.draws`: the compiled core is handed the whole run's).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import pinocchio as pin

from ...exceptions import InvalidParameterError
from ...model import base_frame_id, base_pose, is_euler_root, joint_indices
from ...resources import MAX_CONTROL_STEPS

#: Samples per block of a sensor's draws (:meth:`Sensor.draws`).
DRAW_BLOCK = 1024


@dataclass(frozen=True)
class Truth:
    """The true state a sensor samples at one control step, of the base or of a mount.

    Attributes:
        t: time [s].
        pose: the frame's pose in the paper's order (x, y, z [m], roll, pitch, yaw [rad]),
            world frame (z up).
        rotation: frame-to-world rotation ``R`` (3, 3).
        twist: the frame's twist in its own axes (``v`` [m/s], ``ω`` [rad/s]) at its origin.
        accel: classical acceleration of the frame's origin in its axes [m/s²] and angular
            acceleration [rad/s²], both the mean over the step just finished.
        joint_q, joint_v: the angles [rad] and rates [rad/s] of the joints after the base.
        gravity: gravity in the world frame [m/s²] (``(0, 0, -9.81)``).
        current: water velocity in the world frame [m/s].
        mounts: the same at every frame a sensor is mounted on, by frame name (the base's
            truth holds them; see :meth:`at`).
    """

    t: float
    pose: np.ndarray
    rotation: np.ndarray
    twist: np.ndarray
    accel: np.ndarray
    joint_q: np.ndarray
    joint_v: np.ndarray
    gravity: np.ndarray
    current: np.ndarray
    mounts: Mapping[str, Truth] = field(default_factory=dict)

    def at(self, mount: str | None) -> Truth:
        """The truth of the frame ``mount`` (None: the base, this one).

        Raises:
            InvalidParameterError: a frame the probe does not track.
        """
        if mount is None:
            return self
        try:
            return self.mounts[mount]
        except KeyError:
            raise InvalidParameterError(
                "mount", mount, f"a frame the probe tracks, one of {sorted(self.mounts)}"
            ) from None


class TruthProbe:
    """Builds the :class:`Truth` of a vehicle's base and joints from ``(q, v, a)`` with
    Pinocchio (the base's frame, LOCAL quantities; the joints after the base), and the same
    at each frame of ``mounts`` (the frames sensors are mounted on).

    Raises:
        InvalidParameterError: a mount that is not a frame of the model.
    """

    def __init__(self, model: pin.Model, current: Any = None, mounts: Iterable[str] = ()) -> None:
        self.model = model
        self.data = model.createData()
        self.frame = base_frame_id(model)
        self.tail_iq, self.tail_idx = joint_indices(model)
        self.current = current
        self.euler = is_euler_root(model)
        self.mounts: dict[str, int] = {}
        for name in mounts:
            if not (isinstance(name, str) and model.existFrame(name)):
                frames = [f.name for f in model.frames][1:]
                raise InvalidParameterError(
                    "mount", name, f"a frame of the vehicle, one of {frames}"
                )
            self.mounts[name] = model.getFrameId(name)

    def _frame(self, fid: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(position [m], rotation, twist, classical acceleration) of frame ``fid``, LOCAL."""
        m, d = self.model, self.data
        pin.updateFramePlacement(m, d, fid)
        vel = pin.getFrameVelocity(m, d, fid, pin.LOCAL)
        acc = pin.getFrameClassicalAcceleration(m, d, fid, pin.LOCAL)
        return (
            d.oMf[fid].translation.copy(),
            d.oMf[fid].rotation.copy(),
            np.concatenate([vel.linear, vel.angular]),
            np.concatenate([acc.linear, acc.angular]),
        )

    def __call__(self, q: np.ndarray, v: np.ndarray, a: np.ndarray, t: float) -> Truth:
        m = self.model
        pin.forwardKinematics(m, self.data, q, v, a)
        _, R, twist, accel = self._frame(self.frame)
        cur = np.zeros(3) if self.current is None else np.asarray(self.current.velocity(t))[:3]
        joint_q = np.asarray(q)[self.tail_iq].copy()
        joint_v = np.asarray(v)[self.tail_idx].copy()
        gravity = np.array(m.gravity.linear)
        mounts = {}
        for name, fid in self.mounts.items():
            p_f, R_f, twist_f, accel_f = self._frame(fid)
            mounts[name] = Truth(
                t, np.concatenate([p_f, pin.rpy.matrixToRpy(R_f)]), R_f, twist_f, accel_f,
                joint_q, joint_v, gravity, cur,
            )  # fmt: skip
        return Truth(
            t=t,
            pose=base_pose(m, q),
            rotation=R,
            twist=twist,
            accel=accel,
            joint_q=joint_q,
            joint_v=joint_v,
            gravity=gravity,
            current=cur,
            mounts=mounts,
        )


@dataclass(frozen=True)
class Reading:
    """One delivered sample: its value, the time it was taken [s] and whether it was
    delivered at this control step (``fresh``) or is held from an earlier one."""

    value: np.ndarray
    t_sample: float
    fresh: bool


class ErrorModel:
    """White noise, constant bias, bias random walk and quantisation of one vector channel.

    Args:
        size: number of components.
        density: white-noise density :math:`N` [unit/√Hz] (scalar or per component).
        bias: constant bias :math:`b_0` [unit].
        bias_walk: bias random walk :math:`\\sigma_b` [unit/(s·√Hz)].
        quantum: quantisation step [unit] (0: none).
        name: the channel's name in the sensor's settings (``"gyro"``: ``gyro_bias``...).
    """

    def __init__(
        self,
        size: int,
        density: Any = 0.0,
        bias: Any = 0.0,
        bias_walk: Any = 0.0,
        quantum: float = 0.0,
        name: str = "",
    ) -> None:
        def key(field: str) -> str:
            return f"{name}_{field}" if name else field

        self.size = size
        self.density = channel_values(key("density"), density, size, low=0.0)
        self.bias0 = channel_values(key("bias"), bias, size)
        self.bias_walk = channel_values(key("bias_walk"), bias_walk, size, low=0.0)
        self.quantum = float(channel_values(key("quantum"), quantum, 1, low=0.0)[0])

    @property
    def ideal(self) -> bool:
        """True when the channel adds nothing."""
        return not (self.density.any() or self.bias0.any() or self.bias_walk.any() or self.quantum)

    def reset(self) -> None:
        """Start the bias walk again from zero."""
        self.walk = np.zeros(self.size)

    @property
    def draws(self) -> tuple[int, int]:
        """Standard normal draws per sample: (white noise, bias walk), each 0 or ``size``."""
        return (self.size if self.density.any() else 0, self.size if self.bias_walk.any() else 0)

    def apply(self, x: np.ndarray, rate: float, noise: np.ndarray, walk: np.ndarray) -> np.ndarray:
        """The corrupted sample of ``x`` taken at ``rate`` [Hz], with this sample's standard
        normal draws of the white noise and of the walk (:attr:`draws` of each)."""
        y = x + self.bias0 + self.walk
        if noise.size:
            y = y + self.density * np.sqrt(rate) * noise
        if walk.size:
            self.walk = self.walk + self.bias_walk * np.sqrt(1.0 / rate) * walk
        if self.quantum:
            y = self.quantum * np.round(y / self.quantum)
        return y


def channel_values(name: str, value: Any, size: int, low: float = -math.inf) -> np.ndarray:
    """A setting of a ``size``-component channel: one real number for every component or
    exactly ``size`` of them, finite, at least ``low`` (text, booleans, nested or wrongly
    sized lists are refused by name).

    Raises:
        InvalidParameterError: anything else.
    """
    what = f"a number or {size} numbers" + (f" >= {low:g}" if low > -math.inf else "")
    items = list(value) if isinstance(value, (list, tuple)) else [value]
    ok = len(items) in (1, size) and all(
        isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_))
        for x in items
    )
    if ok:
        x = np.array(items, dtype=float)
        ok = bool(np.all(np.isfinite(x)) and np.all(x >= low))
    if not ok:
        raise InvalidParameterError(name, value, what)
    return np.broadcast_to(x, (size,)).copy()


class Sensor(ABC):
    """A sensor: rate, latency, dropouts and an error model per channel.

    Args:
        rate: sample rate [Hz] (a sample every ``round(1/(rate·Δt))`` control steps).
        latency: delay from sampling to delivery [s] (rounded to control steps).
        dropout: probability that a sample is lost, in [0, 1).
        mount: the name of the vehicle's frame the sensor is fixed to (None: its base);
            what it reads is that frame's (:meth:`Truth.at`). The built-in estimators move
            readings of sensors on frames fixed to the base to the base
            (:mod:`biofish_pin.sensing.mounting`).

    Attributes:
        kind: the registry name of the sensor's type.
        size: the length of a reading.
        frame: what the reading is and in which frame (docs and tables).
    """

    kind: ClassVar[str]
    size: ClassVar[int]
    frame: ClassVar[str]
    #: the frame the sensor is fixed to (None: the base)
    mount: str | None = None

    def __init__(
        self, rate: float, latency: float = 0.0, dropout: float = 0.0, mount: str | None = None
    ) -> None:
        if mount is not None and not (isinstance(mount, str) and mount):
            raise InvalidParameterError("mount", mount, "the name of a frame of the vehicle")
        self.mount = mount
        self.rate = float(channel_values("rate", rate, 1, low=0.0)[0])
        if self.rate == 0.0:
            raise InvalidParameterError("rate", rate, "a sample rate > 0 [Hz]")
        self.latency = float(channel_values("latency", latency, 1, low=0.0)[0])
        d = float(channel_values("dropout", dropout, 1, low=0.0)[0])
        if d >= 1.0:
            raise InvalidParameterError("dropout", dropout, "a probability in [0, 1)")
        self.dropout = d

    #: the error model of a single-channel sensor (set by its constructor)
    noise: ErrorModel

    def channels(self) -> list[ErrorModel]:
        """The error models of the reading's parts, in order (their sizes add to ``size``);
        a single-channel sensor's is its :attr:`noise`."""
        return [self.noise]

    @abstractmethod
    def ideal(self, truth: Truth) -> np.ndarray:
        """The error-free reading of ``truth``."""

    def reset(self, dt: float, seed: int, index: int) -> None:
        """Prepare a run with control period ``dt`` [s]; draws from ``(seed, index)``."""
        step = self.rate * dt  # samples per control step (underflows to 0 for a tiny rate)
        period, delay = (1.0 / step if step > 0.0 else math.inf), self.latency / dt
        if not period <= MAX_CONTROL_STEPS:
            raise InvalidParameterError(
                f"{self.kind}.rate",
                self.rate,
                f"a rate sampling at least once in {MAX_CONTROL_STEPS} control steps of {dt:g} s",
            )
        if not delay <= MAX_CONTROL_STEPS:
            raise InvalidParameterError(
                f"{self.kind}.latency",
                self.latency,
                f"a latency under {MAX_CONTROL_STEPS} control steps of {dt:g} s (the longest run)",
            )
        self.period = max(1, int(round(period)))
        self.delay = int(round(delay))
        self.rng = np.random.default_rng([seed, index])
        self._blocks: list[tuple[np.ndarray, np.ndarray]] = []
        self._columns = self._draw_columns()
        for c in self.channels():
            c.reset()
        self._queue: deque[tuple[int, float, np.ndarray]] = deque()
        self.latest: Reading | None = None
        self.samples = 0
        self.dropped = 0

    def step(self, p: int, truth: Truth) -> Reading | None:
        """The reading at control step ``p``: sample when due, deliver what is due."""
        if p % self.period == 0:
            u, z = self._block(self.samples // DRAW_BLOCK)
            k = self.samples % DRAW_BLOCK
            self.samples += 1
            lost = self.dropout > 0.0 and u[k] < self.dropout
            if lost:
                self.dropped += 1
            else:
                ideal = self.ideal(truth.at(self.mount))
                self._queue.append((p + self.delay, truth.t, self.corrupt(ideal, z[k])))
        fresh = None
        while self._queue and self._queue[0][0] <= p:
            _, ts, value = self._queue.popleft()
            fresh = Reading(value, ts, True)
        if fresh is not None:
            self.latest = fresh
        elif self.latest is not None and self.latest.fresh:
            self.latest = Reading(self.latest.value, self.latest.t_sample, False)
        return self.latest

    @property
    def normals(self) -> int:
        """Standard normal draws per sample (every channel's white noise, then every walk)."""
        return sum(sum(c.draws) for c in self.channels())

    def _block(self, b: int) -> tuple[np.ndarray, np.ndarray]:
        """Block ``b`` of the draws: ``DRAW_BLOCK`` dropout uniforms (none without dropouts)
        and ``(DRAW_BLOCK, normals)`` standard normals, drawn in block order."""
        while len(self._blocks) <= b:
            u = self.rng.random(DRAW_BLOCK) if self.dropout > 0.0 else np.zeros(0)
            self._blocks.append((u, self.rng.standard_normal((DRAW_BLOCK, self.normals))))
        return self._blocks[b]

    def draws(self, samples: int) -> tuple[np.ndarray, np.ndarray]:
        """The draws of the first ``samples`` samples of a run: dropout uniforms
        ``(samples,)`` (empty without dropouts) and normals ``(samples, normals)``, the
        numbers :meth:`step` reads (after :meth:`reset`)."""
        blocks = [self._block(b) for b in range(-(-samples // DRAW_BLOCK))]
        u = np.concatenate([b[0] for b in blocks] or [np.zeros(0)])[
            : samples if self.dropout else 0
        ]
        z = np.concatenate([b[1] for b in blocks] or [np.zeros((0, self.normals))])[:samples]
        return np.ascontiguousarray(u), np.ascontiguousarray(z)

    def _draw_columns(self) -> list[tuple[slice, slice]]:
        """Each channel's columns in a row of normals: (white noise, walk)."""
        sizes = [c.draws for c in self.channels()]
        noise_at = np.cumsum([0] + [n for n, _ in sizes])
        walk_at = noise_at[-1] + np.cumsum([0] + [w for _, w in sizes])
        return [
            (slice(noise_at[i], noise_at[i + 1]), slice(walk_at[i], walk_at[i + 1]))
            for i in range(len(sizes))
        ]

    def corrupt(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """``x`` through each channel's error model, with this sample's row ``z`` of normals
        (every channel's white noise, then every channel's walk; after :meth:`reset`)."""
        out, k = [], 0
        for c, (noise, walk) in zip(self.channels(), self._columns, strict=True):
            out.append(c.apply(x[k : k + c.size], self.rate, z[noise], z[walk]))
            k += c.size
        return np.concatenate(out)
