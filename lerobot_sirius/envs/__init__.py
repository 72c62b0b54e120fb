"""Simulated worlds: robosuite tasks as Gymnasium environments, registered with LeRobot and Gymnasium.

Importing this package registers ``--env.type=robosuite`` with LeRobot and the gym ids
``lerobot_sirius/<task>`` (lazily: robosuite is imported only when an environment is made).
``import lerobot_sirius`` imports it (:mod:`lerobot_sirius.plugins`).
"""

import gymnasium as gym

from lerobot_sirius.envs.configuration_robosuite import GYM_NAMESPACE, RobosuiteEnvConfig
from lerobot_sirius.envs.robosuite_env import TASK_HORIZONS

for _task in TASK_HORIZONS:
    if f"{GYM_NAMESPACE}/{_task}" not in gym.registry:
        gym.register(
            id=f"{GYM_NAMESPACE}/{_task}",
            entry_point="lerobot_sirius.envs.robosuite_env:RobosuiteEnv",
            kwargs={"task": _task},
        )

__all__ = ["RobosuiteEnvConfig"]
