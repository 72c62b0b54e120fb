"""Scripted experts: reactive controllers that act from privileged simulator state.

An expert decides each step from the current state alone (plus a short grasp timer), so it can take
over from whatever state a robot policy left behind; the simulated operator relies on that. Each
episode draws a *style* (speed, approach and grasp offsets, hover height, action noise) from the
ranges in ``ExpertStyleConfig``, so that demonstrations vary the way human ones do. Narrow ranges
give near-identical demonstrations; wide ones (or large noise) give a weaker expert, which is how a
partially successful warm-start policy can be produced.

Experts also expose a state-derived ``stage`` (an ordered task milestone) and a ``progress`` score;
the simulated operator uses them to notice lack of progress, dropped objects and bottlenecks.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field

import numpy as np
import robosuite.utils.transform_utils as T

from lerobot_sirius.envs.robosuite_env import ACTION_DIM, RobosuiteEnv
from lerobot_sirius.experts.style import ExpertStyleConfig

# OSC_POSE's default action scaling in robosuite: one unit of action moves 5 cm / 0.5 rad per step.
OSC_POS_SCALE = 0.05
OSC_ROT_SCALE = 0.5
GRIPPER_OPEN, GRIPPER_CLOSE = -1.0, 1.0
# Gripper pointing straight down, fingers closing along the world y axis at yaw 0.
DOWN = np.diag([1.0, -1.0, -1.0])


@dataclass
class ControlConfig:
    """Gains and tolerances shared by the experts' point-to-point moves."""

    position_gain: float = 10.0  # action units per metre of error (before the speed multiplier)
    rotation_gain: float = 3.0  # action units per radian of error
    min_move: float = 0.3  # smallest position action (units) while outside the deadband
    deadband: float = 0.003  # metres: position error left uncorrected
    align_tolerance: float = 0.008  # metres: xy error under which the descent may start
    realign_tolerance: float = 0.02  # metres: xy error that sends a descending gripper back up
    height_tolerance: float = 0.015  # metres: height above the grasp point counted as "there"
    close_steps: int = 8  # steps the gripper is held closed before checking the grasp
    progress_scale: float = 0.05  # metres: distance at which the progress term is halved


@dataclass
class ExpertConfig:
    """Style ranges and control constants of an expert."""

    style: ExpertStyleConfig = field(default_factory=ExpertStyleConfig)
    control: ControlConfig = field(default_factory=ControlConfig)


def yaw_of(rotation: np.ndarray) -> float:
    """Heading of a rotation matrix's x axis in the world xy plane."""
    return float(np.arctan2(rotation[1, 0], rotation[0, 0]))


def nearest_equivalent(target: float, current: float, period: float) -> float:
    """The angle equal to ``target`` modulo ``period`` that is closest to ``current``."""
    return current + (target - current + period / 2) % period - period / 2


class ScriptedExpert(abc.ABC):
    """Base class: per-episode style, noise, pose servoing; subclasses define phases and stages."""

    stages: tuple[str, ...] = ()
    # Stages that end a bottleneck: an operator that took over before one hands back once it is reached.
    milestones: tuple[int, ...] = ()
    critical_phases: frozenset[str] = frozenset()

    def __init__(self, config: ExpertConfig | None = None, seed: int | None = None):
        self.config = config or ExpertConfig()
        self._seeds = np.random.default_rng(seed)
        self.phase = "reach"
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        """Start an episode: draw its style (from ``seed`` if given) and clear the grasp timer."""
        episode_seed = int(self._seeds.integers(2**31)) if seed is None else seed
        self._rng = np.random.default_rng(episode_seed)
        self.style = self.config.style.sample(self._rng)
        self._closed_for = 0
        self._held = False
        self.phase = "reach"

    def act(self, env: RobosuiteEnv) -> np.ndarray:
        """This step's action (float32, shape (7,), in [-1, 1]) for the state of ``env``."""
        action = self.plan(env.unwrapped)
        action[:6] += self._rng.normal(0.0, self.style.action_noise, 6)
        return np.clip(action, -1.0, 1.0).astype(np.float32)

    @abc.abstractmethod
    def plan(self, env: RobosuiteEnv) -> np.ndarray:
        """Noise-free action for the current state; sets ``self.phase``."""

    @abc.abstractmethod
    def stage(self, env: RobosuiteEnv) -> int:
        """Index into ``stages`` of the milestone the task state has reached."""

    @abc.abstractmethod
    def distance_to_goal(self, env: RobosuiteEnv) -> float:
        """Metres still to go within the current stage (what ``progress`` rewards shrinking)."""

    def progress(self, env: RobosuiteEnv) -> float:
        """Stage plus a bounded bonus for closing in on the stage's goal; higher is further along."""
        env = env.unwrapped
        return self.stage(env) + 1.0 / (1.0 + self.distance_to_goal(env) / self.config.control.progress_scale)

    def servo(self, env: RobosuiteEnv, target_pos: np.ndarray, target_yaw: float,
              gripper: float) -> np.ndarray:
        """Action moving the eef toward ``target_pos`` pointing down at heading ``target_yaw``."""
        control = self.config.control
        eef_pos = env.raw_obs["robot0_eef_pos"]
        current = T.quat2mat(env.raw_obs["robot0_eef_quat"])
        target = T.euler2mat(np.array([0.0, 0.0, target_yaw])) @ DOWN
        rot_error = T.quat2axisangle(T.mat2quat(target @ current.T))
        action = np.zeros(ACTION_DIM)
        gain = control.position_gain * self.style.speed
        error = target_pos - eef_pos
        move = gain * error
        # OSC leaves a steady-state error for small goals (gravity, friction): never ask for less
        # than ``min_move`` outside the deadband.
        size = float(np.linalg.norm(move))
        if np.linalg.norm(error) > control.deadband and size < control.min_move:
            move *= control.min_move / size
        action[:3] = np.clip(move, -1.0, 1.0)
        action[3:6] = np.clip(control.rotation_gain * rot_error, -1.0, 1.0)
        action[6] = gripper
        return action

    def eef_yaw(self, env: RobosuiteEnv) -> float:
        return yaw_of(T.quat2mat(env.raw_obs["robot0_eef_quat"]))

    def pick(self, env: RobosuiteEnv, grasp_pos: np.ndarray, grasp_yaw: float, grasped: bool) -> np.ndarray:
        """Reach the hover point above ``grasp_pos``, descend, close, wait; re-open and retry on a miss."""
        control = self.config.control
        eef = env.raw_obs["robot0_eef_pos"]
        hover = grasp_pos + np.array([*self.style.approach_offset, self.style.hover_height])
        to_grasp = float(np.linalg.norm(eef[:2] - grasp_pos[:2]))
        to_hover = float(np.linalg.norm(eef[:2] - hover[:2]))
        high = eef[2] > grasp_pos[2] + self.style.hover_height / 2
        at_grasp = to_grasp < control.align_tolerance and eef[2] < grasp_pos[2] + control.height_tolerance
        if self._closed_for > 0 or at_grasp:
            return self._close(env, grasp_pos, grasp_yaw, grasped)
        descending = self.phase == "grasp" and to_grasp < control.realign_tolerance
        far = to_hover > control.align_tolerance if high else to_grasp > control.realign_tolerance
        if far and not descending:
            self.phase = "reach"
            return self.servo(env, hover, grasp_yaw, GRIPPER_OPEN)
        self.phase = "grasp"
        return self.servo(env, grasp_pos, grasp_yaw, GRIPPER_OPEN)

    def _close(self, env: RobosuiteEnv, grasp_pos: np.ndarray, grasp_yaw: float, grasped: bool) -> np.ndarray:
        """Hold the grasp pose with the gripper closed; after ``close_steps`` without a grasp, re-open."""
        self.phase = "grasp"
        self._closed_for += 1
        if self._closed_for > self.config.control.close_steps and not grasped:
            self._closed_for = 0
            return self.servo(env, grasp_pos, grasp_yaw, GRIPPER_OPEN)
        if grasped and self._closed_for > self.config.control.close_steps:
            self._closed_for = 0
        return self.servo(env, grasp_pos, grasp_yaw, GRIPPER_CLOSE)
