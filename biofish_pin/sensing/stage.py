r"""The sensing stage of the loop: plant → sensors → estimator → controller.

:class:`SensedController` wraps any :class:`~biofish_pin.control.Controller`.  At every
control step it builds the true state of the base and tail (:class:`~biofish_pin.sensing.sensors.Truth`,
with the mean acceleration of the step just finished, :math:`(v(p) - v(p-1))/\Delta t`), lets
the suite's sensors sample it, lets the estimator turn the readings into a
:class:`~biofish_pin.sensing.estimation.StateEstimate`, and calls the law on the estimated
:math:`\hat q, \hat v` (Pinocchio's coordinates of either root, through
:func:`~biofish_pin.model.base_configuration` and :func:`~biofish_pin.model.base_velocity`).
When the law reads an acceleration (``Controller.acceleration``: the TDE family), it reads the estimator's
(:class:`~biofish_pin.control.acceleration.ProvidedAcceleration`): the estimator owns the
whole measurement, so the law's own ``estimator`` and ``filter_time_constant`` are not used.

It logs what the controller saw: after a run the result carries ``q_measured`` and
``v_measured`` beside the true ``q`` and ``v`` (``SimulationResult.as_measured()`` gives the
run as the controller saw it, for any metric).

On the compiled backend a stage of the built-in sensors and estimators in front of a law
with a compiled form runs inside the core (``cpp/sensing.cpp``, the twin of this module);
any other stage runs here, over the compiled plant, actuator and log, as a Python law does.
Both read the sensors' draws of :meth:`~biofish_pin.sensing.sensors.Sensor.draws`, so both
give the same run.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._validation import check_positive
from ..control import Controller
from ..control.acceleration import ProvidedAcceleration
from ..exceptions import InvalidParameterError
from ..model import base_acceleration, base_configuration, base_velocity, joint_indices
from ..references.trajectories import ReferenceSample
from .estimation import Estimator, StateEstimate, default_estimator
from .estimation import get as get_estimator
from .estimation.base import rpy_rates
from .mounting import Mounts
from .sensors import SensorSuite, TruthProbe, load_suite


class SensedController(Controller):
    """A law that reads what the sensors and an estimator give it (module docstring).

    Args:
        law: the controller.
        suite: a :class:`~biofish_pin.sensing.sensors.SensorSuite`, a suite name or a TOML path.
        estimator: an :class:`~biofish_pin.sensing.estimation.Estimator` or a registered name.
        dt: control period Δt [s].
        current: the true plant's current (a DVL over the water reads relative to it).
        seed: seed of the sensors' draws.

    Attributes:
        q_log, v_log, a_log: what the law read at every control step of the last run (of a
            run of the stage in Python): q, v and the estimator's acceleration (None at the
            first step, and for a law that reads none).
        python_stage: run the stage in Python even on the compiled backend (the readable
            reference the compiled stage is tested against; default False: a stage of the
            built-in sensors and estimators in front of a compiled law runs in the core).
    """

    python_stage: bool = False

    def __init__(
        self,
        law: Controller,
        suite: SensorSuite | str,
        estimator: Estimator | str = "difference",
        *,
        dt: float,
        current: Any = None,
        seed: int = 0,
    ) -> None:
        if not isinstance(law, Controller):
            raise InvalidParameterError("law", law, "a Controller")
        super().__init__(law.model)
        self.law = law
        self.suite = load_suite(suite)
        self.estimator = (
            get_estimator(estimator).build() if isinstance(estimator, str) else estimator
        )
        if not isinstance(self.estimator, Estimator):
            raise InvalidParameterError("estimator", estimator, "an Estimator or a registered name")
        self.estimator.check_suite(self.suite)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise InvalidParameterError("seed", seed, "a non-negative integer")
        self.dt, self.seed = check_positive("dt", dt), int(seed)
        self.mounts = Mounts(law.model, self.suite, fixed_only=self.estimator.reads_base_frame)
        mounted = sorted({s.mount for s in self.suite.sensors.values() if s.mount is not None})
        self.probe = TruthProbe(law.model, current, mounts=mounted)
        self._base_dof = law.model.nv - len(joint_indices(law.model)[1])
        # a law that reads an acceleration (Controller.acceleration) reads the estimator's
        self.measures_acceleration = law.acceleration is not None
        self._acc = ProvidedAcceleration()
        if self.measures_acceleration:
            law.acceleration = self._acc
        self.reset()

    @property
    def commands_every_coordinate(self) -> bool:  # type: ignore[override]
        """The law's (the stage adds no actuation of its own)."""
        return bool(self.law.commands_every_coordinate)

    @property
    def last_inertia(self) -> np.ndarray | None:  # type: ignore[override]
        """The law's M̄ of its last step (Lemma 1 is logged from it)."""
        return self.law.last_inertia

    def reset(self) -> None:
        self.law.reset()
        self.suite.reset(self.dt, self.seed)
        self._p = 0
        self._v_prev: np.ndarray | None = None
        self.q_log: list[np.ndarray] = []
        self.v_log: list[np.ndarray] = []
        self.a_log: list[np.ndarray | None] = []

    def _coordinates(self, est: StateEstimate) -> tuple[np.ndarray, np.ndarray]:
        m = self.model
        q = base_configuration(m, est.pose, est.joint_q)
        v = np.concatenate([base_velocity(m, est.pose, est.pose_dot), est.joint_v])
        return q, v

    def step(self, q: np.ndarray, v: np.ndarray, ref: ReferenceSample, t: float) -> np.ndarray:
        self._check_state(q, v)
        a = np.zeros(self.nv) if self._v_prev is None else (v - self._v_prev) / self.dt
        truth = self.probe(q, v, a, t)
        if self._p == 0:
            R = truth.rotation
            start = StateEstimate(
                truth.pose,
                np.concatenate([R @ truth.twist[:3], rpy_rates(truth.pose[3:], truth.twist[3:])]),
                truth.joint_q,
                truth.joint_v,
            )
            self.estimator.reset(self.dt, start, self.suite)
        readings = self.suite.step(self._p, truth)
        if self.estimator.reads_base_frame:
            readings = self.mounts.to_base(self.suite, readings, self.estimator.state.pose[3:])
        est = self.estimator.update(readings, self._p)
        q_hat, v_hat = self._coordinates(est)
        if self.measures_acceleration and self._p > 0 and est.pose_ddot is not None:
            base = base_acceleration(self.model, est.pose, est.pose_dot, est.pose_ddot)
            tail = est.joint_a if est.joint_a is not None else np.zeros(self.nv - self._base_dof)
            self._acc.value = np.concatenate([base, tail])
        self.q_log.append(q_hat)
        self.v_log.append(v_hat)
        self.a_log.append(self._acc.value if self._p > 0 else None)
        self._p += 1
        self._v_prev = v.copy()
        return self.law.step(q_hat, v_hat, ref, t)

    def applied(self, tau: np.ndarray) -> None:
        self.law.applied(tau)

    def measured(self, rows: int, log_every: int) -> tuple[np.ndarray, np.ndarray]:
        """What the law read at the logged rows of a run (``rows`` of every ``log_every``)."""
        q = np.array(self.q_log[::log_every][:rows])
        v = np.array(self.v_log[::log_every][:rows])
        if 0 < len(q) < rows:  # the final sample of a run: no control step read it, so the
            q = np.vstack([q, np.repeat(q[-1:], rows - len(q), axis=0)])  # last read is held
            v = np.vstack([v, np.repeat(v[-1:], rows - len(v), axis=0)])
        return q, v


def sense(
    law: Controller,
    sensors: str | SensorSuite,
    estimator: str | Estimator | None,
    *,
    dt: float,
    current: Any = None,
    seed: int = 0,
) -> Controller:
    """``law`` behind a sensing stage of ``sensors`` and ``estimator`` (None: the suite's
    default, :func:`~biofish_pin.sensing.estimation.default_estimator`), or ``law`` itself
    for the ``ideal`` suite (the exact state)."""
    suite = load_suite(sensors)
    if suite.ideal:
        return law
    chosen = default_estimator(suite) if estimator is None else estimator
    return SensedController(law, suite, chosen, dt=dt, current=current, seed=seed)
