"""Gymnasium environments of biofish_pin (``pip install biofish_pin[gym]``).

Importing this module registers:

* ``biofish/Swim-v0``: swim along a path with the three CPG commands as actions;
* ``biofish/SwimTorque-v0``: the same with the two tail torques as actions;
* ``biofish/SwimVector-v0`` (``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``
  or :class:`~biofish_pin.envs.swim_vector.SwimVectorEnv`): N gait environments stepped
  together on the compiled core.

``gymnasium.make("biofish/Swim-v0", path="circle")`` passes keyword arguments to
:class:`~biofish_pin.envs.swim_env.SwimEnv`; ``gymnasium.make_vec(..., num_envs=N,
vectorization_mode="async")`` runs N of them in worker processes.
"""

from __future__ import annotations

import gymnasium as gym

from .swim_env import SwimEnv
from .swim_vector import SwimVectorEnv

ENTRY = "biofish_pin.envs.swim_env:SwimEnv"

if "biofish/Swim-v0" not in gym.registry:
    gym.register(id="biofish/Swim-v0", entry_point=ENTRY, kwargs={"action": "gait"})
    gym.register(id="biofish/SwimTorque-v0", entry_point=ENTRY, kwargs={"action": "torque"})
    gym.register(
        id="biofish/SwimVector-v0",
        entry_point=ENTRY,
        vector_entry_point="biofish_pin.envs.swim_vector:SwimVectorEnv",
        kwargs={"action": "gait"},
    )

__all__ = ["SwimEnv", "SwimVectorEnv"]
