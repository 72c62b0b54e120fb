"""Scripted expert for robosuite ``Lift``: grasp the cube from above and raise it."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lerobot_sirius.envs.robosuite_env import RobosuiteEnv
from lerobot_sirius.envs.robosuite_lib import transform_utils as T
from lerobot_sirius.experts.base import (
    GRIPPER_CLOSE,
    GRIPPER_OPEN,
    ExpertConfig,
    ScriptedExpert,
    yaw_of,
)


@dataclass
class LiftGeometry:
    """Task constants the Lift expert plans with (metres)."""

    grasp_depth: float = 0.0  # eef height relative to the cube centre when closing
    lift_height: float = 0.12  # how far above its grasp height the cube is carried
    success_height: float = 0.04  # robosuite's success: cube this far above the table


@dataclass
class LiftExpertConfig(ExpertConfig):
    geometry: LiftGeometry = field(default_factory=LiftGeometry)
    # Per stage (reach, grasped, lifted): slow tail of the expert's own episodes (at most 50 and 3
    # frames over seeds 0-29), with room for a re-grasp.
    finish_frames: tuple[int, ...] = (60, 15, 0)


class LiftExpert(ScriptedExpert):
    """Reach above the cube, descend, close, lift; heading follows the cube's faces."""

    stages = ("reach", "grasped", "lifted")
    milestones = (2,)
    critical_phases = frozenset({"grasp"})

    def __init__(self, config: LiftExpertConfig | None = None, seed: int | None = None):
        super().__init__(config or LiftExpertConfig(), seed)

    def grasped(self, env: RobosuiteEnv) -> bool:
        sim_env = env.sim_env
        return bool(sim_env._check_grasp(gripper=sim_env.robots[0].gripper, object_geoms=sim_env.cube))

    def plan(self, env: RobosuiteEnv) -> np.ndarray:
        geometry: LiftGeometry = self.config.geometry
        cube = env.raw_obs["cube_pos"]
        cube_rot = T.quat2mat(env.raw_obs["cube_quat"])
        back_off = self._back_off(env, GRIPPER_CLOSE if self.grasped(env) else GRIPPER_OPEN)
        if back_off is not None:
            return back_off
        yaw = self.grasp_heading(env, yaw_of(cube_rot), np.pi / 2)
        if self.grasped(env):
            self.phase = "lift"
            eef = env.raw_obs["robot0_eef_pos"]
            table = env.sim_env.table_offset[2]
            target = np.array([eef[0], eef[1], table + geometry.success_height + geometry.lift_height])
            return self.servo(env, target, yaw, GRIPPER_CLOSE)
        shift = self.style.grasp_offset * cube_rot[:, 0]
        grasp = cube + shift + np.array([0.0, 0.0, geometry.grasp_depth])
        return self.pick(env, grasp, yaw, grasped=False)

    def stage(self, env: RobosuiteEnv) -> int:
        if env.is_success():
            return 2
        return 1 if self.grasped(env) else 0

    def distance_to_goal(self, env: RobosuiteEnv) -> float:
        stage = self.stage(env)
        if stage == 0:
            return float(np.linalg.norm(env.raw_obs["robot0_eef_pos"] - env.raw_obs["cube_pos"]))
        if stage == 1:
            table = env.sim_env.table_offset[2]
            return max(0.0, table + self.config.geometry.success_height - float(env.raw_obs["cube_pos"][2]))
        return 0.0
