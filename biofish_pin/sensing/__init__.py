"""What a controller reads: sensors (:mod:`.sensors`), state estimators (:mod:`.estimation`)
and the sensing stage between the plant and the law (:mod:`.stage`)."""

from . import estimation, sensors
from .stage import SensedController, sense

__all__ = ["SensedController", "estimation", "sense", "sensors"]
