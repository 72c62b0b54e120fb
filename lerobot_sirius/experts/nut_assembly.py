"""Scripted expert for robosuite ``NutAssemblySquare``: grasp the handle, carry, lower onto the peg."""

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
    nearest_equivalent,
    yaw_of,
)

TABLE_GEOM = "table_collision"  # robosuite's name for the table top's collision geom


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
    # The one of them that needs the least reach (handle towards the robot): preferred once the expert
    # had to recover with the nut in hand, since a sideways handle puts the gripper at the edge of the
    # arm's reach.
    reach_heading: float = np.pi
    retreat_height: float = 0.1  # how far the open gripper rises after releasing the nut
    # Largest roll and pitch actions while carrying: a gripper a policy left tilted is levelled
    # gently, or the nut swings out of the fingers (the expert's own carries stay level anyway) ...
    carry_tilt_rate: float = 0.3
    # ... and the largest turning action too while the nut hangs tilted by more than this (radians).
    gentle_tilt: float = 0.14
    # A nut carried tilted by more than this (radians), or turned in the fingers by more than
    # regrasp_twist, is held badly (a policy's grasp, a slip): it is set down and grasped again, since
    # it would fall out or jam on the way (the expert's own grasps stay within a few degrees); after
    # max_regrasps such tries the grasp is kept as it is.
    regrasp_tilt: float = 0.45
    regrasp_twist: float = 0.35
    max_regrasps: int = 2
    rest_clearance: float = 0.015  # metres above its resting height at which a nut counts as set down
    # A nut is set down at least this far (metres, centre to peg axis) from the peg, moved towards the
    # robot first if need be: lowered next to the peg it lands tilted on the peg's foot, out of reach
    # of a clean grasp ...
    set_down_clearance: float = 0.1
    # ... and no farther than this (metres, horizontally) from the robot's base: the handle may point
    # away from the robot, and a grasp far out leaves the arm stretched, the elbow near its stop, for
    # the carry. The nut starts 0.46-0.50 from the base (seeds 0-19); the peg stands 0.80 away.
    set_down_reach: float = 0.6
    half_thickness: float = 0.01  # the nut's centre above the table when it lies flat


@dataclass
class NutAssemblyExpertConfig(ExpertConfig):
    geometry: NutGeometry = field(default_factory=NutGeometry)
    # Per stage (reach, grasped, over_peg, on_peg, done): 95th percentiles over seeds 0-39 were 156,
    # 88, 34 (means 130, 76, 22); on_peg is passed through in a few frames.
    finish_frames: tuple[int, ...] = (160, 90, 35, 15, 0)


class NutAssemblySquareExpert(ScriptedExpert):
    """Reach the nut's handle, grasp it, carry the nut over the square peg, align, lower, release."""

    stages = ("reach", "grasped", "over_peg", "on_peg", "done")
    # Two bottlenecks: the grasp (cleared once the handle is held) and the insertion (cleared only
    # by the task itself: carrying, aligning and lowering the nut are one move).
    milestones = (1, 4)
    critical_phases = frozenset({"grasp", "insert"})
    # Setting a badly held nut down (and letting go) to grasp it again: the robot holding it so is
    # trouble.
    alarm_phases = {"set_down": "bad_grasp", "let_go": "bad_grasp"}  # noqa: RUF012

    def __init__(self, config: NutAssemblyExpertConfig | None = None, seed: int | None = None):
        super().__init__(config or NutAssemblyExpertConfig(), seed)

    @staticmethod
    def _nut(env: RobosuiteEnv):
        return env.sim_env.nuts[env.sim_env.nut_id]

    def grasped(self, env: RobosuiteEnv) -> bool:
        sim_env = env.sim_env
        return bool(sim_env._check_grasp(gripper=sim_env.robots[0].gripper, object_geoms=self._nut(env)))

    def lift_recovers(self, env: RobosuiteEnv) -> bool:
        """A nut held over the peg and jammed there is lifted clear before anything else is tried."""
        return self.holding(env) and self.stage(env) == 2

    def holding(self, env: RobosuiteEnv) -> bool:
        """Grasped now, or grasped before and the handle is still between the fingers (contacts flicker)."""
        gap = np.linalg.norm(env.raw_obs["robot0_eef_pos"] - self._handle_pos(env))
        self._held = self.grasped(env) or (self._held and bool(gap < self.config.geometry.hold_tolerance))
        return self._held

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._regrasp = False
        self.regrasps = 0
        self.carry_recoveries = 0

    def recover(self, env: RobosuiteEnv) -> None:
        """As the base class; a recovery with the nut in hand also makes the carry prefer the handle
        towards the robot (``reach_heading``) from then on."""
        self.carry_recoveries += int(self.holding(env.unwrapped))
        super().recover(env)

    def another_heading_helps(self, env: RobosuiteEnv) -> bool:
        """Only with the nut in hand (another quarter turn over the peg): without it, the grasp's only
        other heading is the same grasp half a turn away, a long turn for nothing."""
        return self.holding(env) and super().another_heading_helps(env)

    def tilt(self, nut_rot: np.ndarray) -> float:
        """Radians between the nut's axis and the vertical."""
        return float(np.arccos(np.clip(nut_rot[2, 2], -1.0, 1.0)))

    def badly_held(self, env: RobosuiteEnv, nut_rot: np.ndarray, scale: float = 1.0) -> bool:
        """The nut hangs tilted in the fingers, or turned relative to them, by more than ``scale``
        times ``regrasp_tilt`` / ``regrasp_twist``."""
        geometry: NutGeometry = self.config.geometry
        twist = abs(nearest_equivalent(yaw_of(nut_rot), self.eef_yaw(env), np.pi) - self.eef_yaw(env))
        return self.tilt(nut_rot) > scale * geometry.regrasp_tilt or twist > scale * geometry.regrasp_twist

    def _set_down(self, env: RobosuiteEnv, grasped: bool) -> np.ndarray:
        """Lower a badly held nut onto the table, open, rise to the approach height; then grasp anew.
        The gripper does not turn while lowering and turns only gently while it lets go."""
        geometry: NutGeometry = self.config.geometry
        eef = env.raw_obs["robot0_eef_pos"]
        nut_z = float(env.raw_obs["SquareNut_pos"][2])
        rest_z = env.sim_env.table_offset[2] + geometry.half_thickness
        # Down until the nut rests, the fingers are that low, or the nut or the gripper touches the
        # table at all: a nut held tilted by its handle stands on its far edge with its centre and the
        # fingers higher, and a gripper tipped over meets the table with its hand first.
        low = min(nut_z, float(eef[2])) <= rest_z + geometry.rest_clearance
        lowered = low or self._touches_table(env)
        if self.phase != "let_go" and grasped and not lowered:
            self.phase = "set_down"
            target = eef - np.array([0.0, 0.0, nut_z - rest_z])
            shift = self._set_down_shift(env)
            if shift is not None:  # over to a clear spot first, at the height it is carried
                target = eef + shift
            action = self.servo(env, target, self.eef_yaw(env), GRIPPER_CLOSE)
            action[3:6] = 0.0  # no turning: the nut is barely held
            return action
        self.phase = "let_go"
        handle_z = float(self._handle_pos(env)[2])
        released = not self.grasped(env)
        if eef[2] > handle_z + self.style.hover_height / 2 and released:
            self._regrasp = self._held = False
            self.regrasps += 1
        rise = self.style.hover_height if released else 0.0  # open in place, then rise
        action = self.servo(env, eef + np.array([0.0, 0.0, rise]), self.eef_yaw(env), GRIPPER_OPEN)
        # Levelled gently: at full rate a tilted gripper flings the nut away as it opens, but a gripper
        # left tipped over keeps the nut hooked in its open fingers.
        action[3:6] = np.clip(action[3:6], -geometry.carry_tilt_rate, geometry.carry_tilt_rate)
        return action

    def _touches_table(self, env: RobosuiteEnv) -> bool:
        """The nut or the gripper (hand or fingers) is in contact with the table top."""
        sim_env = env.sim_env
        grippers = sim_env.robots[0].gripper.values()  # robosuite keys a robot's grippers by arm
        geoms = [*self._nut(env).contact_geoms, *(g for gripper in grippers for g in gripper.contact_geoms)]
        return bool(sim_env.check_contact(geoms, TABLE_GEOM))

    def _set_down_shift(self, env: RobosuiteEnv) -> np.ndarray | None:
        """The horizontal move, towards the robot's base, that takes the nut ``set_down_clearance`` from
        the peg and within ``set_down_reach`` of the base (None once it is there)."""
        geometry: NutGeometry = self.config.geometry
        nut = env.raw_obs["SquareNut_pos"][:2]
        inward = self._base_pos(env)[:2] - nut
        distance = max(float(np.linalg.norm(inward)), 1e-6)
        gap = float(np.linalg.norm(nut - self._peg_pos(env)[:2]))
        needed = max(geometry.set_down_clearance - gap, distance - geometry.set_down_reach)
        if needed <= self.config.control.deadband:
            return None
        return np.array([*(inward / distance * (needed + self.config.control.deadband)), 0.0])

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
        back_off = self._back_off(env, GRIPPER_CLOSE if grasped else GRIPPER_OPEN)
        if back_off is not None:
            return back_off
        if self._on_peg(env):
            self.phase = "release"
            rise = 0.0 if grasped else self.config.geometry.retreat_height
            return self.servo(env, eef + np.array([0.0, 0.0, rise]), self.eef_yaw(env), GRIPPER_OPEN)
        if grasped and self.phase != "let_go":
            # Set down while badly held; a nut that settles back in the fingers is carried on.
            badly = self.badly_held(env, nut_rot, 0.5 if self.phase == "set_down" else 1.0)
            self._regrasp = badly and self.regrasps < self.config.geometry.max_regrasps
        if self._regrasp:
            return self._set_down(env, grasped)
        if grasped:
            return self._carry(env, yaw_of(nut_rot))
        shift = self.config.geometry.grasp_shift + self.style.grasp_offset
        grasp = self._handle_pos(env) + shift * nut_rot[:, 0]
        grasp[2] += self.config.geometry.grasp_depth
        yaw = self.grasp_heading(env, yaw_of(nut_rot), np.pi)
        return self.pick(env, grasp, yaw, grasped=False)

    def _carry(self, env: RobosuiteEnv, nut_yaw: float) -> np.ndarray:
        """Lift the nut above the peg top, move it over the peg, turn it square, lower it."""
        geometry: NutGeometry = self.config.geometry
        nut = env.raw_obs["SquareNut_pos"]
        eef = env.raw_obs["robot0_eef_pos"]
        peg = self._peg_pos(env)
        eef_yaw = self.eef_yaw(env)
        # Any quarter turn fits the square peg; the handle must not point away from the robot (out of
        # reach); of the rest, prefer a short turn that leaves the wrist near its neutral heading, and
        # never one that would wind the wrist against its joint limit. After a recovery with the nut in
        # hand, the handle towards the robot comes first (a sideways handle can leave the peg just out
        # of reach). Not after a regrasp: the nut is set down within reach, and the turn to that heading
        # from a fresh grasp can be two radians with the nut in hand.
        turns = {nearest_equivalent(h, nut_yaw, 2 * np.pi) - nut_yaw: h for h in geometry.handle_headings}

        def cost(turn: float) -> float:
            detour = 2 * np.pi if self.carry_recoveries and turns[turn] != geometry.reach_heading else 0.0
            return abs(turn) + abs(eef_yaw + turn) + detour

        yaw_error = self.choose_turn(env, list(turns), cost=cost)
        target_yaw = eef_yaw + yaw_error
        offset = float(np.linalg.norm(peg[:2] - nut[:2]))
        carry_z = self._carry_height(env)
        above = nut[2] > peg[2] + geometry.peg_height + geometry.min_clearance
        aligned = offset < geometry.insert_tolerance and abs(yaw_error) < geometry.yaw_tolerance
        # Lowering starts aligned; once started only a drift past insert_abort stops it (the servo
        # re-centres on the way down), not one past the tolerance that started it.
        lowering = (self.phase == "insert" or not above) and offset < geometry.insert_abort
        if (above and aligned) or lowering:
            self.phase = "insert"
            goal = np.array([peg[0], peg[1], env.sim_env.table_offset[2] + geometry.insert_depth])
        else:
            self.phase = "carry"
            goal = np.array([*(peg[:2] if above else nut[:2]), carry_z])
        action = self.servo(env, eef + goal - nut, target_yaw, GRIPPER_CLOSE)
        gentle = self.tilt(T.quat2mat(env.raw_obs["SquareNut_quat"])) > geometry.gentle_tilt
        turning = slice(3, 6) if gentle else slice(3, 5)
        action[turning] = np.clip(action[turning], -geometry.carry_tilt_rate, geometry.carry_tilt_rate)
        return action

    def needs_reach(self, env: RobosuiteEnv) -> bool:
        """Placing the nut on the peg, at the far end of the arm's reach."""
        return self.stage(env.unwrapped) >= 2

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
