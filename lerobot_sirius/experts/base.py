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

from lerobot_sirius.envs.robosuite_env import ACTION_DIM, RobosuiteEnv
from lerobot_sirius.envs.robosuite_lib import transform_utils as T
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
    # radians: a new heading is only chosen if the last (wrist) joint is predicted to end this far
    # inside its limits (a policy may leave the wrist wound up; turning further would jam it at the
    # limit) ...
    wrist_margin: float = 0.0
    # ... while the heading already chosen (within keep_heading radians of it) is kept unless it is
    # predicted wrist_slack radians beyond them (the prediction is rough), so the choice does not flip.
    wrist_slack: float = 0.1
    keep_heading: float = 0.3
    # radians: the most heading change one servo command asks for (a half turn has no direction).
    max_turn: float = np.pi / 2
    # radians: an arm joint this close to one of its limits is against its stop (``pinned``).
    stop_margin: float = 0.05


@dataclass
class RecoveryConfig:
    """How an expert that is stuck backs off and tries again (``ScriptedExpert.recover``).

    It goes *home*: back to the arm's start posture, gripper pointing down above the table at heading 0,
    from where any part of the task is in easy reach, so a jam in an odd posture (a wrist wound
    against a limit, a forearm rolled over) does not recur. The way home is a straight line in joint
    space (``posture_move``), not in the gripper's pose: a policy can leave a joint against its stop,
    and a move to the home pose may then need that joint to go further (the arm sways in place, seed
    1048 of docs/benchmarks.md), while every step along the joint-space line moves each joint towards
    its start angle, which lies inside its limits. After a jam with a joint against its stop the same
    heading is tried again (the posture was at fault); after any other jam, another.

    An arm stretched nearly straight (a policy pushed it to the edge of its reach) cannot go home
    directly: its elbow is singular there, and which move bends it depends on the posture. So an arm
    within ``unfold_margin`` of straight (or one that the way home stretches that far) first tries short
    moves in turn, commanding no rotation (an orientation the arm cannot reach blocks the translation
    too), until the elbow is ``unfold_margin`` from straight.

    Before that, an expert jammed while it carries an object (``lift_recovers``: say, a nut caught on
    the rim of the peg) first does what a person would: it lifts straight up by ``lift_height``, keeping
    the object and its heading, and tries again from there on another heading. Only a second jam in
    the same episode sends it home (``max_lifts``).
    """

    home_frames: int = 60  # most control steps the move home lasts
    posture_step: float = 0.5  # radians: the largest joint step asked for per control step on the way
    posture_tolerance: float = 0.1  # radians: every joint this close to its start angle ends the move
    tolerance: float = 0.01  # metres: distance from the lift's goal at which the lift ends early
    # Radians between the elbow and its straight limit under which the arm counts as stretched (the
    # expert's own motions keep more than 0.35) ...
    straight_margin: float = 0.18
    # ... the moves tried then, at full speed (towards the base, up and outwards, up, down) ...
    unfold_moves: tuple[str, ...] = ("in", "up_out", "up", "down")
    unfold_frames: int = 10  # ... for this many steps each ...
    unfold_margin: float = 0.5  # ... until the elbow is this far from straight
    # Panda's elbow is its fourth joint; its upper limit is the straight arm.
    elbow_joint: int = 3
    lift_height: float = 0.06  # metres the first back-off of a carried object rises
    lift_frames: int = 25  # most control steps that lift lasts (it ends early within ``tolerance``)
    max_lifts: int = 1  # lifts per episode before a jam sends the expert home


@dataclass
class ExpertConfig:
    """Style ranges, control constants and timing of an expert."""

    style: ExpertStyleConfig = field(default_factory=ExpertStyleConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    recovery: RecoveryConfig = field(default_factory=RecoveryConfig)
    # Control steps the expert needs to finish the task from each stage, in the slow tail of its own
    # episodes from the start pose (about the 95th percentile over seeded rollouts); the simulated
    # operator's clock compares them with the time left, and its stall check with time in a stage.
    finish_frames: tuple[int, ...] = ()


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
    # Phases the expert enters only to undo a bad state (set down a badly held object ...), and the
    # trouble each means when the robot is in control: the robot has got itself there.
    alarm_phases: dict[str, str] = {}  # noqa: RUF012  (read-only class constant)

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
        self.recoveries = 0
        self.lifts = 0
        self._lift_target: np.ndarray | None = None
        self._back_off_plan: list[str] = []
        self._unfolded = False
        self._heading: float | None = None
        self._avoid_heading: float | None = None  # the heading it was jammed on, tried last

    def bottleneck(self, stage: int) -> int:
        """Index of the bottleneck a task at ``stage`` is in: the first milestone above ``stage``."""
        later = [i for i, m in enumerate(self.milestones) if m > stage]
        return later[0] if later else len(self.milestones) - 1

    def frames_to_finish(self, env: RobosuiteEnv) -> int:
        """Control steps the expert would still need to finish from the current stage (slow tail)."""
        frames = self.config.finish_frames
        return int(frames[min(self.stage(env.unwrapped), len(frames) - 1)]) if frames else 0

    def stage_frames(self, stage: int) -> int:
        """Control steps the expert spends in ``stage`` in the slow tail of its own episodes."""
        frames = self.config.finish_frames
        if not frames:
            return np.iinfo(np.int32).max
        stage = min(stage, len(frames) - 1)
        return int(frames[stage] - (frames[stage + 1] if stage + 1 < len(frames) else 0))

    def needs_reach(self, env: RobosuiteEnv) -> bool:
        """Whether the current step of the task may need the arm stretched out (default: never)."""
        return False

    @property
    def recovering(self) -> bool:
        return bool(self._back_off_plan)

    @property
    def backtracking(self) -> bool:
        """Deliberately undoing progress (a recovery, setting an object down to grasp it again)."""
        return self.recovering or self.phase in self.alarm_phases

    @staticmethod
    def joints(env: RobosuiteEnv) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The arm's joint angles and their lower and upper limits (radians)."""
        sim, robot = env.sim_env.sim, env.sim_env.robots[0]
        low, high = sim.model.jnt_range[robot._ref_joint_indexes].T
        return np.array(sim.data.qpos[robot._ref_joint_pos_indexes]), low, high

    def elbow_margin(self, env: RobosuiteEnv) -> float:
        """Radians the elbow can still straighten before its limit (small: the arm is outstretched)."""
        angles, _, high = self.joints(env)
        joint = self.config.recovery.elbow_joint
        return float(high[joint] - angles[joint])

    def outstretched(self, env: RobosuiteEnv) -> bool:
        """The arm is stretched nearly straight, where it jams (see ``RecoveryConfig``)."""
        return self.elbow_margin(env.unwrapped) < self.config.recovery.straight_margin

    def lift_recovers(self, env: RobosuiteEnv) -> bool:
        """Whether lifting what it carries may free a jam here (default: never; see ``RecoveryConfig``)."""
        return False

    def recover(self, env: RobosuiteEnv) -> None:
        """The expert is stuck: lift what it carries, or go home (unfolding an outstretched arm first;
        see ``RecoveryConfig``), then plan afresh."""
        env = env.unwrapped
        recovery = self.config.recovery
        self.recoveries += 1
        if self.lifts < recovery.max_lifts and self.lift_recovers(env):
            self.lifts += 1
            self._lift_target = env.raw_obs["robot0_eef_pos"] + np.array([0.0, 0.0, recovery.lift_height])
            self._back_off_plan = ["lift"] * recovery.lift_frames
            self._unfolded = True  # a lift keeps the arm's posture: no unfolding before it
        else:
            stretched = self.elbow_margin(env) < recovery.unfold_margin
            self._back_off_plan = (self._unfold_plan() if stretched else []) + ["home"] * recovery.home_frames
            self._unfolded = stretched
        self._closed_for = 0
        self._avoid_heading = self._heading if self.another_heading_helps(env) else None
        self._heading = None

    def another_heading_helps(self, env: RobosuiteEnv) -> bool:
        """Whether the next try should avoid the heading the expert jammed on. Not after a jam with a
        joint against its stop: the posture was at fault, and the move home undoes it."""
        return not self.pinned(env)

    def pinned(self, env: RobosuiteEnv) -> bool:
        """Some arm joint is within ``stop_margin`` of one of its limits."""
        angles, low, high = self.joints(env)
        return bool(np.min(np.minimum(angles - low, high - angles)) < self.config.control.stop_margin)

    def _unfold_plan(self) -> list[str]:
        recovery = self.config.recovery
        return [move for move in recovery.unfold_moves for _ in range(recovery.unfold_frames)]

    def _base_pos(self, env: RobosuiteEnv) -> np.ndarray:
        """Position of the robot's base (its root body)."""
        sim = env.sim_env.sim
        body = sim.model.body_name2id(env.sim_env.robots[0].robot_model.root_body)
        return np.array(sim.data.body_xpos[body])

    def _back_off(self, env: RobosuiteEnv, gripper: float) -> np.ndarray | None:
        """The recovery action while one is under way, else None."""
        recovery = self.config.recovery
        plan = self._back_off_plan
        if plan and plan[0] not in ("home", "lift") and self.elbow_margin(env) >= recovery.unfold_margin:
            del plan[: plan.index("home")]  # unfolded: go home
        if plan and plan[0] == "home" and not self._unfolded and self.outstretched(env):
            plan[:0] = self._unfold_plan()  # the way home stretched the arm: unfold it first (once)
            self._unfolded = True
        if not plan:
            return None
        move = plan.pop(0)
        self.phase = "recover"
        eef = env.raw_obs["robot0_eef_pos"]
        base = self._base_pos(env)
        if move == "lift":
            if np.linalg.norm(self._lift_target - eef) < recovery.tolerance:
                plan.clear()
            action = self.servo(env, self._lift_target, self.eef_yaw(env), gripper)
            action[3:6] = 0.0  # straight up: turning comes with the next try
            return action
        if move == "home":
            return self.posture_move(env, gripper)
        inward = np.zeros(3)
        inward[:2] = base[:2] - eef[:2]
        inward /= max(float(np.linalg.norm(inward)), 1e-6)
        up = np.array([0.0, 0.0, 1.0])
        direction = {"in": inward, "up_out": up - inward, "up": up, "down": -up}[move]
        action = np.zeros(ACTION_DIM)
        action[:3] = direction / np.linalg.norm(direction)
        action[6] = gripper
        return action

    def posture_move(self, env: RobosuiteEnv, gripper: float) -> np.ndarray:
        """One step of the way home in joint space: the end-effector motion ``J dq`` of a joint step
        ``dq`` along the straight line to the arm's start posture, which lies inside the joints' limits
        all the way (they bound a box), so no joint is pushed against its stop on the way; ends the
        recovery's plan once every joint is within ``posture_tolerance`` of home."""
        recovery = self.config.recovery
        sim, robot = env.sim_env.sim, env.sim_env.robots[0]
        to_home = np.asarray(robot.init_qpos) - self.joints(env)[0]
        if np.abs(to_home).max() < recovery.posture_tolerance:
            self._back_off_plan.clear()
        step = to_home * min(1.0, recovery.posture_step / max(float(np.abs(to_home).max()), 1e-9))
        site = sim.model.site_id2name(robot.eef_site_id["right"])
        columns = robot._ref_joint_vel_indexes
        action = np.zeros(ACTION_DIM)
        action[:3] = sim.data.get_site_jacp(site).reshape(3, -1)[:, columns] @ step / OSC_POS_SCALE
        action[3:6] = sim.data.get_site_jacr(site).reshape(3, -1)[:, columns] @ step / OSC_ROT_SCALE
        action[:6] /= max(1.0, float(np.abs(action[:6]).max()))
        action[6] = gripper
        return action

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

    def servo(
        self, env: RobosuiteEnv, target_pos: np.ndarray, target_yaw: float, gripper: float
    ) -> np.ndarray:
        """Action moving the eef toward ``target_pos`` pointing down at heading ``target_yaw``."""
        control = self.config.control
        eef_pos = env.raw_obs["robot0_eef_pos"]
        current = T.quat2mat(env.raw_obs["robot0_eef_quat"])
        eef_yaw = yaw_of(current)
        # Turn towards ``target_yaw`` the way it is given (not the short way round), a bit at a time.
        target_yaw = eef_yaw + float(np.clip(target_yaw - eef_yaw, -control.max_turn, control.max_turn))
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

    def wrist_after(self, env: RobosuiteEnv, turn: float) -> tuple[float, float, float]:
        """The last arm joint's angle after turning the heading by ``turn`` (it turns against the
        heading), and that joint's limits."""
        angles, low, high = self.joints(env)
        return float(angles[-1]) - turn, float(low[-1]), float(high[-1])

    def choose_turn(self, env: RobosuiteEnv, turns: list[float], cost=abs) -> float:
        """The cheapest (``cost``) of the heading changes ``turns`` that leaves the wrist inside its
        limits by ``wrist_margin`` (for the heading chosen before: not beyond them by ``wrist_slack``);
        if none does, the one that leaves it furthest inside."""
        control = self.config.control
        eef_yaw = self.eef_yaw(env)

        def room(turn: float) -> float:
            angle, low, high = self.wrist_after(env, turn)
            return min(angle - low, high - angle)

        def allowed(turn: float) -> bool:
            kept = self._heading is not None and abs(eef_yaw + turn - self._heading) < control.keep_heading
            return room(turn) >= (-control.wrist_slack if kept else control.wrist_margin)

        def total(turn: float) -> float:  # after a jam, another heading first (approach another way)
            avoided = self._avoid_heading
            jammed_on = avoided is not None and abs(eef_yaw + turn - avoided) < control.keep_heading
            return cost(turn) + (4 * np.pi if jammed_on else 0.0)

        ok = [turn for turn in turns if allowed(turn)]
        turn = min(ok, key=total) if ok else max(turns, key=room)
        self._heading = eef_yaw + turn
        return turn

    def grasp_heading(self, env: RobosuiteEnv, object_yaw: float, period: float) -> float:
        """The heading equal to ``object_yaw`` modulo ``period`` nearest the current one among those the
        wrist can reach without coming close to its joint limit."""
        eef_yaw = self.eef_yaw(env)
        nearest = nearest_equivalent(object_yaw, eef_yaw, period)
        return eef_yaw + self.choose_turn(env, [nearest + k * period - eef_yaw for k in (-1, 0, 1)])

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
