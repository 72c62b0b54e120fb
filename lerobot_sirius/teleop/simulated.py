"""A simulated human operator: a scripted expert that watches the robot and takes over when needed.

It stands in for a competent person behind a SpaceMouse wherever the record loop expects a
``GatedTeleoperator``; the team (policy + operator) should always finish the task. Each step it
compares the robot's proposed action with what its expert would do, and watches the task's progress
and the clock:

* *Trouble* is any of: the robot's action departs from the expert's by more than
  ``divergence_threshold`` during a critical phase (grasp, insertion); no progress for
  ``no_progress_frames`` frames; the robot dawdles in one stage much longer than the expert would
  (``stall_factor``); it stretches the arm out nearly straight where the task does not need it
  (``overreach_margin``: an outstretched arm jams); it holds the object so badly that the expert
  would set it down and grasp it again; the held object was dropped. A spell of trouble ends only
  after ``clear_frames`` trouble-free frames, so one clean frame does not restart the reaction. Like
  a person, the operator reacts late: it takes over once trouble has lasted ``reaction_frames``
  frames (the delay that PREINTV labels model).
* *The clock*: once the time left is no more than what the expert needs to finish from the current
  stage (``time_margin`` times its slow-tail ``finish_frames``, plus ``time_reserve_frames``), it takes
  over at once and keeps control to the end.
* *Hand-back*: only once the bottleneck it took over at is cleared (the expert's next milestone) and
  has stayed cleared for ``stable_frames`` frames, outside a critical phase, with time to spare
  (``handback_slack_frames`` beyond the clock's threshold), and never at the last bottleneck (the task
  itself: it never leaves the success hold to the robot). Cleared without that time to spare, it
  keeps control to the end and logs a ``keep``. The ``max_failures``-th takeover at the
  same bottleneck keeps control to the end. A held object dropped or held so badly that the expert
  grasps it again is a failure of the grasp, whatever the stage: that takeover counts at the grasp
  bottleneck, and the operator hands back once its own new grasp has held (a person fixes the grasp,
  then lets the robot carry on). Nothing counts as cleared while the expert backtracks.
* *Stuck*: while in control, if its own expert makes no progress for ``stuck_frames`` frames while
  the arm hardly moves (jammed: a pose it cannot reach), or for ``stuck_loop_frames`` however it
  moves (a grasp that keeps missing), or finds the arm outstretched where the task does not need
  it (left so by the robot), the expert recovers (unfolds the arm, goes home) and tries again. An
  arm the robot left with a joint against its stop (``pinned``) is taken home first, the way a
  person frees a contorted arm before going on (outside the moves that need the arm's full reach).

* *Attention*: with ``attention=on_request`` it watches only the frames of a help request from the
  robot's risk predictor (``on_help_request``), the ``attention_frames`` after its last one, and the
  frames it drives; on an unwatched frame it notices nothing, and when it looks again it judges from
  what it then sees, not from what it missed (docs/risk.md). In a fleet, an allocator decides which
  frames it watches instead (``assign``), among those it wants to, and whether the frames of a robot
  that waits for it are still judged (its timers run, it cannot act).

Stage falls (a grasp contact lost) count only once they last ``stage_debounce_frames`` frames, since
contacts flicker. With no robot action (demonstrations) it always acts. Given the same seed, it makes
the same decisions. ``trace()`` returns what it did in the current episode (an ``OperatorTrace``).

The operator reads privileged simulator state, as a person watching would see it, so it needs the
environment: call ``attach(env)`` before the first ``gate``; the observation passed to ``gate`` is not
used. It never reads future states.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
from lerobot.teleoperators.config import TeleoperatorConfig

from lerobot_sirius.envs.robosuite_env import ACTION_NAMES, RobosuiteEnv
from lerobot_sirius.errors import SiriusDataError, check_choice
from lerobot_sirius.experts import ExpertStyleConfig, make_expert
from lerobot_sirius.teleop.config import Attention
from lerobot_sirius.teleop.gated import GatedTeleoperator, OperatorCommand
from lerobot_sirius.teleop.operator_trace import (
    HANDBACK,
    KEEP,
    OPERATOR,
    RECOVER,
    ROBOT,
    TAKEOVER,
    OperatorEvent,
    OperatorTrace,
)

TIME_SHORT = "time_short"
FINAL_BOTTLENECK = "final_bottleneck"
REPEAT_FAILURE = "repeat_failure"
DROPPED = "dropped"
# A hand-back the operator did not choose: a fleet's allocator sent it to a riskier robot.
PREEMPTED = "preempted"


@TeleoperatorConfig.register_subclass("simulated")
@dataclass(kw_only=True)
class SimulatedOperatorConfig(TeleoperatorConfig):
    """How the simulated operator judges the robot (frames are control steps, 20 per second)."""

    # The task whose scripted expert drives (record sets it to the robot's task).
    task: str = "NutAssemblySquare"
    # Seeds the expert's per-episode style when reset_episode gets no seed.
    seed: int = 0
    # Frames trouble must last before the operator takes over (the human reaction delay).
    reaction_frames: int = 15
    # L2 distance between the robot's and the expert's 7-D actions that counts as trouble during a
    # critical phase (grasp, insertion).
    divergence_threshold: float = 0.6
    # Frames without a rise of the expert's progress score that count as trouble.
    no_progress_frames: int = 20
    # Smallest rise of the progress score that counts as progress.
    progress_epsilon: float = 0.01
    # Frames the robot may spend in one stage (since it reached it, or since the hand-back), as a
    # multiple of the expert's slow-tail time for that stage; longer counts as trouble (dawdling).
    stall_factor: float = 0.8
    # Radians between the elbow and its straight limit under which the robot, outside the moves that
    # need the arm's full reach (placing the nut on the far peg), is overreaching: trouble, since an
    # outstretched arm jams.
    overreach_margin: float = 0.8
    # Consecutive trouble-free frames that end a spell of trouble (one clean frame does not).
    clear_frames: int = 5
    # Frames a fall of the task stage must last to count (grasp contacts flicker).
    stage_debounce_frames: int = 5
    # Frames the milestone past the bottleneck must hold before the operator hands back.
    stable_frames: int = 10
    # Multiplier on the expert's slow-tail frames to finish from the current stage ...
    time_margin: float = 1.2
    # ... plus these frames (room for a regrasp or a recovery from the state the robot left: from a
    # nut the robot held, the expert took up to ~190 frames where its own slow tail is 90): with no
    # more time left, the operator takes over at once and keeps control.
    time_reserve_frames: int = 60
    # Hand back only with this many frames to spare beyond that threshold (a real chance for the robot).
    handback_slack_frames: int = 60
    # The takeover at the same bottleneck with this count keeps control to the end.
    max_failures: int = 2
    # While the operator drives: frames without progress, with the end effector never more than
    # stuck_motion metres and stuck_turn radians away from where they began, after which its expert
    # is jammed and backs off to try again ...
    stuck_frames: int = 25
    stuck_motion: float = 0.02
    stuck_turn: float = 0.1
    # ... or frames without progress however it moves (a retry loop that goes nowhere).
    stuck_loop_frames: int = 100
    # Ranges of the expert's per-episode style.
    style: ExpertStyleConfig = field(default_factory=ExpertStyleConfig)
    # always: every frame is watched. on_request: only the frames of a help request (``--risk.path``)
    # and the attention_frames after its last one, and while the operator drives; what happens
    # unwatched is not seen, so a failure there ends the episode as a failure (docs/risk.md).
    attention: str = Attention.ALWAYS
    attention_frames: int = 40


@dataclass
class _Watch:
    """Per-episode bookkeeping of the operator."""

    frame: int = 0
    active: bool = False
    trouble_since: int | None = None
    clean_since: int | None = None
    best_progress: float = -np.inf
    improved_at: int = 0
    stage: int = 0  # debounced stage
    stage_since: int = 0  # frame the debounced stage last changed, or of the last hand-back
    lower_since: int | None = None  # first frame of a not yet counted stage fall
    peak_stage: int = 0
    handback_stage: int = 0
    hold: str | None = None  # why the operator keeps control to the end (None: it may hand back)
    cleared_since: int | None = None  # first frame the hand-back milestone held
    failures: dict[int, int] = field(default_factory=dict)  # takeovers per bottleneck
    poses: deque = field(default_factory=deque)  # recent (eef position, eef quaternion)
    takeovers: list[int] = field(default_factory=list)
    handbacks: list[int] = field(default_factory=list)


class SimulatedOperator(GatedTeleoperator):
    """Scripted-expert operator with human-like gating; see the module docstring."""

    config_class = SimulatedOperatorConfig
    name = "simulated"

    def __init__(self, config: SimulatedOperatorConfig):
        super().__init__(config)
        self.config = config
        self.expert = make_expert(config.task, seed=config.seed)
        self.expert.config.style = config.style
        self.env: RobosuiteEnv | None = None
        self.watch = _Watch()
        self.reason: str | None = None
        self._trace = OperatorTrace()
        self._last_action = np.zeros(len(ACTION_NAMES), dtype=np.float32)
        check_choice(config.attention, list(Attention), "--teleop.attention")
        self._since_request: int | None = None
        self._attended = True
        self._assigned: bool | None = None
        self._judging = False

    def attach(self, env: RobosuiteEnv) -> None:
        """Give the operator the environment whose privileged state it watches."""
        self.env = env.unwrapped

    @property
    def is_connected(self) -> bool:
        return self.env is not None

    def connect(self, calibrate: bool = True) -> None:
        if self.env is None:
            raise SiriusDataError("--teleop.type=simulated: attach(env) must be called before connect()")

    def get_action(self) -> dict[str, float]:
        return dict(zip(ACTION_NAMES, self._last_action.tolist(), strict=True))

    def disconnect(self) -> None:
        self.env = None

    def reset_episode(self, seed: int | None = None) -> None:
        self.expert.reset(seed)
        self.watch = _Watch()
        self.reason = None
        horizon = int(getattr(self.env, "horizon", 0) or 0)
        self._trace = OperatorTrace(seed=seed, horizon=horizon)
        self._since_request, self._attended = None, True

    def on_help_request(self, requesting: bool) -> None:
        if requesting:
            self._since_request = 0
        elif self._since_request is not None:
            self._since_request += 1

    @property
    def attending(self) -> bool:
        return self._attended

    @property
    def wants_attention(self) -> bool:
        """Whether an operator on call would look at this frame: in a request window, or in control."""
        if self.watch.active:
            return True
        return self._since_request is not None and self._since_request <= self.config.attention_frames

    @property
    def trouble_frames(self) -> float:
        """How urgently the robot needs this operator by the operator's own judgement (an oracle
        allocator's key, recording/fleet.py): infinite when in control or short of time, else the
        frames its trouble spell has lasted, 0 when there is none. Meaningful while judged."""
        if self.watch.active or (self.env is not None and self.time_short()):
            return float("inf")
        since = self.watch.trouble_since
        return 0.0 if since is None else float(self.watch.frame - since + 1)

    def assign(self, assigned: bool | None, judging: bool = False) -> None:
        """A fleet's allocator decides whether one of its operators watches this robot's next frames
        (recording/fleet.py); None leaves it to ``attention``. ``judging``: unwatched, its judgement
        still runs on the robot's frames (progress and trouble timers, no takeover), so a robot that
        waits for an operator is not blind and the operator who comes knows how long it has been in
        trouble (``--fleet.judge_waiting``)."""
        self._assigned, self._judging = assigned, judging

    def _watches(self) -> bool:
        """Whether this frame is seen: as assigned in a fleet; else always, or in a request window, or
        while in control."""
        if self._assigned is not None:
            return self._assigned
        return self.config.attention == Attention.ALWAYS or self.wants_attention

    def _look_away(self, stage: int) -> None:
        """An unwatched frame: no trouble is noticed, and on looking back the operator judges from
        the state it then sees (progress, peak stage), not from what it missed."""
        watch = self.watch
        watch.trouble_since = watch.clean_since = None
        watch.improved_at, watch.best_progress = watch.frame, self.expert.progress(self.env)
        watch.peak_stage = stage

    def trace(self) -> OperatorTrace:
        """What the operator did in the current episode so far (takeovers, hand-backs, recoveries, keeps)."""
        return self._trace

    def time_left(self) -> int:
        """Control steps left before the horizon, this one included."""
        env = self.env
        horizon = int(getattr(env, "horizon", 0) or 0)
        elapsed = int(getattr(env, "elapsed_steps", self.watch.frame))
        return horizon - elapsed if horizon else np.iinfo(np.int32).max

    def time_short(self) -> bool:
        """Whether the time left is at or below the clock's threshold (take over and keep control)."""
        return self.time_left() <= self.clock_threshold()

    def clock_threshold(self) -> float:
        """Time left at or below which the operator takes over at once and keeps control."""
        needed = self.expert.frames_to_finish(self.env)
        return self.config.time_margin * needed + self.config.time_reserve_frames

    def gate(self, observation: dict, robot_action: np.ndarray | None) -> OperatorCommand:
        if self.env is None:
            raise SiriusDataError("--teleop.type=simulated: call attach(env) before gate()")
        expert_action = self.expert.act(self.env)
        self._last_action = expert_action
        if robot_action is None:
            return OperatorCommand(active=True, action=expert_action)
        watch = self.watch
        stage = self._debounced_stage(self.expert.stage(self.env))
        self._attended = self._watches()
        proposal = np.asarray(robot_action, dtype=np.float32).reshape(-1)
        if not self._attended:
            if self._judging:
                self._track_progress(stage)
                self._time_trouble(stage, proposal, expert_action)
            else:
                self._look_away(stage)
            self._end_frame(stage)
            return OperatorCommand(active=False)
        self._track_progress(stage)
        if watch.active:
            self._maybe_recover(stage)
            self._maybe_hand_back(stage)
        else:
            self._maybe_take_over(stage, proposal, expert_action)
        self._end_frame(stage)
        return OperatorCommand(active=watch.active, action=expert_action if watch.active else None)

    def _end_frame(self, stage: int) -> None:
        watch, trace = self.watch, self._trace
        trace.frames = watch.frame + 1
        trace.last_stage, trace.last_active = stage, watch.active
        if self.time_left() == 1:
            trace.horizon_holder = OPERATOR if watch.active else ROBOT
        watch.frame += 1

    def _debounced_stage(self, raw: int) -> int:
        """The stage, with falls counted only once they have lasted ``stage_debounce_frames``."""
        watch = self.watch
        before = watch.stage
        if raw >= watch.stage:
            watch.stage, watch.lower_since = raw, None
        elif watch.lower_since is None:
            watch.lower_since = watch.frame
        lasted = 0 if watch.lower_since is None else watch.frame - watch.lower_since + 1
        if lasted >= self.config.stage_debounce_frames:
            watch.stage, watch.lower_since = raw, None
        if watch.stage != before:
            watch.stage_since = watch.frame
        return watch.stage

    def _track_progress(self, stage: int) -> None:
        watch = self.watch
        progress = self.expert.progress(self.env)
        if progress > watch.best_progress + self.config.progress_epsilon:
            watch.best_progress, watch.improved_at = progress, watch.frame
        watch.peak_stage = max(watch.peak_stage, stage)

    def trouble(self, stage: int, robot_action: np.ndarray, expert_action: np.ndarray) -> str | None:
        """Why the robot is in trouble at this frame, or None."""
        watch = self.watch
        if watch.peak_stage > 0 and stage == 0:
            return DROPPED
        if self.expert.phase in self.expert.alarm_phases:
            return self.expert.alarm_phases[self.expert.phase]
        if watch.frame - watch.improved_at >= self.config.no_progress_frames:
            return "no_progress"
        if watch.frame - watch.stage_since > self.config.stall_factor * self.expert.stage_frames(stage):
            return "stalled"
        stretched = self.expert.elbow_margin(self.env) < self.config.overreach_margin
        if stretched and not self.expert.needs_reach(self.env):
            return "overreach"
        critical = self.expert.phase in self.expert.critical_phases
        if critical and np.linalg.norm(robot_action - expert_action) > self.config.divergence_threshold:
            return "divergence"
        return None

    def _maybe_take_over(self, stage: int, robot_action: np.ndarray, expert_action: np.ndarray) -> None:
        if self.time_short():
            self.reason = TIME_SHORT
            self._take_over(stage, hold=TIME_SHORT)
        elif self._time_trouble(stage, robot_action, expert_action):
            self._take_over(stage)

    def _time_trouble(self, stage: int, robot_action: np.ndarray, expert_action: np.ndarray) -> bool:
        """Run the trouble timer on this frame: a spell starts at the first frame of trouble and ends
        after ``clear_frames`` clean ones; whether it has lasted ``reaction_frames``."""
        watch = self.watch
        reason = self.trouble(stage, robot_action, expert_action)
        if reason is None:
            if watch.trouble_since is not None:
                watch.clean_since = watch.frame if watch.clean_since is None else watch.clean_since
                if watch.frame - watch.clean_since + 1 >= self.config.clear_frames:
                    watch.trouble_since = watch.clean_since = None
            return False
        watch.clean_since = None
        if watch.trouble_since is None:
            watch.trouble_since, self.reason = watch.frame, reason
        return watch.frame - watch.trouble_since >= self.config.reaction_frames

    def failed_stage(self, stage: int) -> int:
        """The stage whose bottleneck a takeover at ``stage`` for ``self.reason`` is a failure of: for a
        grasp failure (dropped, or held badly), the stage below the last milestone reached."""
        grasp_failures = {DROPPED, *self.expert.alarm_phases.values()}
        reached = [m for m in self.expert.milestones if m <= stage]
        return reached[-1] - 1 if self.reason in grasp_failures and reached else stage

    def _take_over(self, stage: int, hold: str | None = None) -> None:
        watch, expert = self.watch, self.expert
        failed = self.failed_stage(stage)
        bottleneck = expert.bottleneck(failed)
        watch.failures[bottleneck] = watch.failures.get(bottleneck, 0) + 1
        final = len(expert.stages) - 1
        later = [m for m in expert.milestones if m > failed]
        watch.handback_stage = later[0] if later else final
        if hold is None and watch.handback_stage >= final:
            hold = FINAL_BOTTLENECK
        if hold is None and watch.failures[bottleneck] >= self.config.max_failures:
            hold = REPEAT_FAILURE
        watch.active, watch.hold = True, hold
        watch.cleared_since = watch.clean_since = None
        # The stuck timer, and the progress it waits for, count from the state taken over.
        watch.improved_at, watch.best_progress = watch.frame, self.expert.progress(self.env)
        watch.poses.clear()
        watch.takeovers.append(watch.frame)
        self._log(TAKEOVER, self.reason or "trouble", stage, bottleneck=bottleneck, hold=hold)
        env = self.env
        if expert.pinned(env) and not (expert.outstretched(env) or expert.needs_reach(env)):
            self._start_recovery(stage, "pinned")  # first free the arm the robot left against a stop

    def _maybe_recover(self, stage: int) -> None:
        watch, config = self.watch, self.config
        raw = self.env.raw_obs
        watch.poses.append((np.array(raw["robot0_eef_pos"]), np.array(raw["robot0_eef_quat"])))
        while len(watch.poses) > config.stuck_frames:
            watch.poses.popleft()
        if self.expert.backtracking:  # progress counts again from where the expert backs off to
            watch.best_progress = min(watch.best_progress, self.expert.progress(self.env))
        if self.expert.recovering:  # the stuck timer runs while the expert plans (a back-off is short)
            watch.improved_at = watch.frame
            watch.poses.clear()
            return
        if self.expert.outstretched(self.env) and not self.expert.needs_reach(self.env):
            self._start_recovery(stage, "outstretched")
            return
        idle = watch.frame - watch.improved_at
        if idle < config.stuck_frames:
            return
        start_pos, start_quat = watch.poses[0]
        moved = max(float(np.linalg.norm(pos - start_pos)) for pos, _ in watch.poses)
        turned = max(
            2.0 * float(np.arccos(min(1.0, abs(float(np.dot(start_quat, quat)))))) for _, quat in watch.poses
        )
        jammed = moved < config.stuck_motion and turned < config.stuck_turn
        if jammed or idle >= config.stuck_loop_frames:
            self._start_recovery(stage, "jammed" if jammed else "no_progress")

    def _start_recovery(self, stage: int, reason: str) -> None:
        watch = self.watch
        self.expert.recover(self.env)
        watch.improved_at = watch.frame
        watch.poses.clear()
        self._log(RECOVER, reason, stage)

    def _maybe_hand_back(self, stage: int) -> None:
        watch = self.watch
        if watch.hold is not None:
            return
        cleared = watch.handback_stage <= stage < len(self.expert.stages) - 1
        if not cleared or self.expert.backtracking:
            watch.cleared_since = None
            return
        if watch.cleared_since is None:
            watch.cleared_since = watch.frame
        stable = watch.frame - watch.cleared_since >= self.config.stable_frames
        calm = self.expert.phase not in self.expert.critical_phases
        if not (stable and calm):
            return
        if self.time_left() <= self.clock_threshold() + self.config.handback_slack_frames:
            watch.hold = TIME_SHORT
            self._log(KEEP, TIME_SHORT, stage, hold=TIME_SHORT)
            return
        self._hand_back(stage, "cleared")

    def _hand_back(self, stage: int, reason: str) -> None:
        watch = self.watch
        watch.active, watch.hold = False, None
        watch.trouble_since = watch.clean_since = watch.cleared_since = None
        watch.handbacks.append(watch.frame)
        watch.improved_at = watch.stage_since = watch.frame
        watch.best_progress = self.expert.progress(self.env)
        watch.peak_stage = stage
        self._log(HANDBACK, reason, stage)

    def release(self) -> None:
        """A fleet's allocator takes this robot's operator away for a riskier robot (pre-emption):
        control, if the operator has it, goes back to the robot at once."""
        if self.watch.active:
            self._hand_back(self.watch.stage, PREEMPTED)
        self._assigned = False

    def _log(
        self, kind: str, reason: str, stage: int, bottleneck: int | None = None, hold: str | None = None
    ) -> None:
        expert = self.expert
        self._trace.events.append(
            OperatorEvent(
                frame=self.watch.frame,
                kind=kind,
                reason=reason,
                stage=stage,
                stage_name=expert.stages[stage],
                phase=expert.phase,
                time_left=self.time_left(),
                bottleneck=bottleneck,
                hold=hold,
            )
        )
