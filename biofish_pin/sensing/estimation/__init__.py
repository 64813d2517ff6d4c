"""State estimation between the sensors and the controller: a registry of estimators.

>>> import biofish_pin as bf
>>> bf.estimation.names()
('difference', 'imu', 'ekf')

``difference``: each sensor for what it says, TDE differencing the estimated rates;
``imu``: the same state with the IMU's acceleration for TDE; ``ekf``: an aided-inertial
navigation filter (:mod:`biofish_pin.sensing.estimation.ekf`), the default behind a suite with
an IMU (:func:`default_estimator`).  A third party registers an
:class:`~biofish_pin.sensing.estimation.base.Estimator` factory in the entry-point group
``biofish_pin.estimators``.
"""

from __future__ import annotations

from ...exceptions import InvalidParameterError
from ...registry import Registry
from ..sensors import SensorSuite
from .base import Estimator, StateEstimate
from .dead_reckoning import DirectEstimator, IMUEstimator
from .ekf import NavigationEKF

#: The registry of estimators (entry-point group ``biofish_pin.estimators``).
registry = Registry("estimator", "biofish_pin.estimators", base=Estimator)
for _cls, _doc in (
    (DirectEstimator, "each sensor for what it says; TDE differences the estimated rates"),
    (
        IMUEstimator,
        "the same state; TDE's acceleration from the IMU (gravity and lever arm removed)",
    ),
    (NavigationEKF, "aided-inertial EKF (Fossen 2021, ch. 14): IMU, DVL, depth, AHRS, fix"),
):
    registry.register(name=_cls.name, factory=_cls, cls=_cls, label=_cls.__name__, doc=_doc)

#: ``names()``, ``get(name)``, ``register(...)``, ...: the registry's methods at module level
names, get, register, unregister, build, label = registry.api()


def default_estimator(suite: SensorSuite) -> str:
    """The estimator a suite runs behind when none is named: the aided-inertial ``ekf`` for a
    suite it can run on (an IMU), else ``difference``. The difference estimator over a DVL held
    for many control steps diverges (docs/sensors.md), so it is never the default of such a
    suite."""
    try:
        NavigationEKF().check_suite(suite)
    except InvalidParameterError:
        return DirectEstimator.name
    return NavigationEKF.name


__all__ = [
    "DirectEstimator",
    "Estimator",
    "IMUEstimator",
    "NavigationEKF",
    "StateEstimate",
    "build",
    "default_estimator",
    "get",
    "label",
    "names",
    "register",
    "registry",
    "unregister",
]
