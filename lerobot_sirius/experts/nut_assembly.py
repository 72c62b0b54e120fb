"""Scripted expert for robosuite ``NutAssemblySquare``: grasp the handle, carry, lower onto the peg."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import robosuite.utils.transform_utils as T

from lerobot_sirius.envs.robosuite_env import RobosuiteEnv
from lerobot_sirius.experts.base import (
    GRIPPER_CLOSE,
    GRIPPER_OPEN,
    ExpertConfig,
    ScriptedExpert,
    nearest_equivalent,
    yaw_of,
)


@dataclass
class NutGeometry:
    """Task constants the nut expert plans with (metres, radians)."""

    grasp_depth: float = 0.0  # eef height relative to the handle site when closing
    grasp_shift: float = 0.008  # grasp point beyond the handle site, away from the nut (fingers clear it)
    hold_tolerance: float = 0.03  # eef-handle distance within which a grasped nut still counts as held
    peg_height: float = 0.1  # peg top above the peg body origin
    clearance: float = 0.08  # how far above the peg top the nut centre is aimed while carried
    min_clearance: float = 0.02  # nut centre above the peg top needed before moving sideways
    insert_depth: float = 0.02  # target nut centre height above the table while lowering
    insert_tolerance: float = 0.005  # xy error of the nut over the peg under which lowering starts
    insert_abort: float = 0.015  # xy error that stops a descent and lifts the nut again
    yaw_tolerance: float = 0.06  # heading error of the nut under which lowering starts
    # Handle headings (world yaw) allowed over the peg: towards the robot or sideways, never away.
    handle_headings: tuple[float, ...] = (np.pi / 2, np.pi, -np.pi / 2)
    retreat_height: float = 0.1  # how far the open gripper rises after releasing the nut


@dataclass
class NutAssemblyExpertConfig(ExpertConfig):
    geometry: NutGeometry = field(default_factory=NutGeometry)


class NutAssemblySquareExpert(ScriptedExpert):
    """Reach the nut's handle, grasp it, carry the nut over the square peg, align, lower, release."""

    stages = ("reach", "grasped", "over_peg", "on_peg", "done")
    milestones = (2, 4)
    critical_phases = frozenset({"grasp", "insert"})

    def __init__(self, config: NutAssemblyExpertConfig | None = None, seed: int | None = None):
        super().__init__(config or NutAssemblyExpertConfig(), seed)

    @staticmethod
    def _nut(env: RobosuiteEnv):
        return env.sim_env.nuts[env.sim_env.nut_id]

    def grasped(self, env: RobosuiteEnv) -> bool:
        sim_env = env.sim_env
        return bool(sim_env._check_grasp(gripper=sim_env.robots[0].gripper, object_geoms=self._nut(env)))

    def holding(self, env: RobosuiteEnv) -> bool:
        """Grasped now, or grasped before and the handle is still between the fingers (contacts flicker)."""
        gap = np.linalg.norm(env.raw_obs["robot0_eef_pos"] - self._handle_pos(env))
        self._held = self.grasped(env) or (self._held and bool(gap < self.config.geometry.hold_tolerance))
        return self._held

    def _peg_pos(self, env: RobosuiteEnv) -> np.ndarray:
        sim_env = env.sim_env
        return np.array(sim_env.sim.data.body_xpos[sim_env.peg1_body_id])

    def _handle_pos(self, env: RobosuiteEnv) -> np.ndarray:
        site = env.sim_env.sim.model.site_name2id(self._nut(env).important_sites["handle"])
        return np.array(env.sim_env.sim.data.site_xpos[site])

    def _on_peg(self, env: RobosuiteEnv) -> bool:
        return bool(env.sim_env.on_peg(env.raw_obs["SquareNut_pos"], 0))

    def _carry_height(self, env: RobosuiteEnv) -> float:
        geometry: NutGeometry = self.config.geometry
        return float(self._peg_pos(env)[2] + geometry.peg_height + geometry.clearance)

    def plan(self, env: RobosuiteEnv) -> np.ndarray:
        nut_rot = T.quat2mat(env.raw_obs["SquareNut_quat"])
        eef = env.raw_obs["robot0_eef_pos"]
        grasped = self.holding(env)
        if self._on_peg(env):
            self.phase = "release"
            rise = 0.0 if grasped else self.config.geometry.retreat_height
            return self.servo(env, eef + np.array([0.0, 0.0, rise]), self.eef_yaw(env), GRIPPER_OPEN)
        if grasped:
            return self._carry(env, yaw_of(nut_rot))
        shift = self.config.geometry.grasp_shift + self.style.grasp_offset
        grasp = self._handle_pos(env) + shift * nut_rot[:, 0]
        grasp[2] += self.config.geometry.grasp_depth
        yaw = nearest_equivalent(yaw_of(nut_rot), self.eef_yaw(env), np.pi)
        return self.pick(env, grasp, yaw, grasped=False)

    def _carry(self, env: RobosuiteEnv, nut_yaw: float) -> np.ndarray:
        """Lift the nut above the peg top, move it over the peg, turn it square, lower it."""
        geometry: NutGeometry = self.config.geometry
        nut = env.raw_obs["SquareNut_pos"]
        eef = env.raw_obs["robot0_eef_pos"]
        peg = self._peg_pos(env)
        eef_yaw = self.eef_yaw(env)
        # Any quarter turn fits the square peg; the handle must not point away from the robot (out of
        # reach); of the rest, prefer a short turn that leaves the wrist near its neutral heading.
        headings = self.config.geometry.handle_headings
        turns = [nearest_equivalent(h, nut_yaw, 2 * np.pi) - nut_yaw for h in headings]
        yaw_error = min(turns, key=lambda turn: abs(turn) + abs(eef_yaw + turn))
        target_yaw = eef_yaw + yaw_error
        offset = float(np.linalg.norm(peg[:2] - nut[:2]))
        carry_z = self._carry_height(env)
        above = nut[2] > peg[2] + geometry.peg_height + geometry.min_clearance
        aligned = offset < geometry.insert_tolerance and abs(yaw_error) < geometry.yaw_tolerance
        if (above and aligned) or (not above and offset < geometry.insert_abort):
            self.phase = "insert"
            goal = np.array([peg[0], peg[1], env.sim_env.table_offset[2] + geometry.insert_depth])
        else:
            self.phase = "carry"
            goal = np.array([*(peg[:2] if above else nut[:2]), carry_z])
        return self.servo(env, eef + goal - nut, target_yaw, GRIPPER_CLOSE)

    def stage(self, env: RobosuiteEnv) -> int:
        if env.is_success():
            return 4
        if self._on_peg(env):
            return 3
        if not self.grasped(env):
            return 0
        nut = env.raw_obs["SquareNut_pos"]
        over = np.linalg.norm(self._peg_pos(env)[:2] - nut[:2]) < self.config.geometry.insert_abort
        return 2 if over else 1

    def distance_to_goal(self, env: RobosuiteEnv) -> float:
        stage = self.stage(env)
        nut = env.raw_obs["SquareNut_pos"]
        if stage == 0:
            return float(np.linalg.norm(env.raw_obs["robot0_eef_pos"] - self._handle_pos(env)))
        if stage == 1:
            peg = self._peg_pos(env)
            return float(np.linalg.norm(np.array([*peg[:2], self._carry_height(env)]) - nut))
        if stage == 2:
            return float(nut[2] - env.sim_env.table_offset[2])
        if stage == 3:
            risen = float(env.raw_obs["robot0_eef_pos"][2] - nut[2])
            return max(0.0, self.config.geometry.retreat_height - risen)
        return 0.0
