"""The record loop: demonstrations, or gated deployment where the operator takes over from the policy.

One loop drives every robot through LeRobot's ``Robot`` interface; simulation is a ``RobosuiteRobot``
(built from ``--env.*`` the gym way, or from ``--robot.type=robosuite_sim``), so tests run the same
code path as a real arm. Each step: observe, let the policy propose, ask the operator whether they
take over, act, record the frame with its class (DEMO without a policy; INTV or ROBOT with one).
PREINTV is derived when the episode is saved. A recurrent policy (``bc_rnn``) is stepped exactly once
a frame, the operator's frames included, so its state follows the episode and its reset schedule
holds; at a hand-back it acts on the proposal it already made from this frame. An action-chunking
policy forgets its plan when the operator takes over (``LoadedPolicy.on_takeover``),
is not asked while the operator drives (the operator is shown its last proposal), and at the
hand-back plans once from the current observation, so the robot never executes a plan made before or
during the intervention.
With a risk predictor (``--risk.path``) each frame is also scored before the operator is asked, and
the operator is told whether the robot requests help (docs/risk.md).
``record(cfg)`` is the Python entry point (the rounds command calls it); it returns a summary dict.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import os
import shutil
import sys
import time
from collections.abc import Callable, Generator, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from lerobot.robots import make_robot_from_config
from lerobot.robots.robot import Robot
from lerobot.utils.constants import ACTION, OBS_STR
from tqdm import tqdm

from lerobot_sirius.action_space import ACTION_NAMES
from lerobot_sirius.compat import (
    build_dataset_frame,
    combine_feature_dicts,
    hw_to_dataset_features,
    keyboard_listener,
)
from lerobot_sirius.console import is_quiet
from lerobot_sirius.data.keys import HANDOVER_FEATURE, HELP_REQUEST_FEATURE, SUCCESS_FEATURE
from lerobot_sirius.data.labels import CLASS_LABELS, NUM_CLASSES, DataClass
from lerobot_sirius.data.round_dataset import HELP_FEATURES, read_labels
from lerobot_sirius.envs.configuration_robosuite import RobosuiteEnvConfig
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.hardware import device_errors, device_label
from lerobot_sirius.policy_loading import LoadedPolicy
from lerobot_sirius.recording.config import SIMULATED_TELEOP, RecordConfig
from lerobot_sirius.recording.interrupts import InterruptGuard
from lerobot_sirius.recording.live_view import LiveView
from lerobot_sirius.recording.rate import RateKeeper
from lerobot_sirius.recording.writer import RoundWriter, killed_in_creation
from lerobot_sirius.risk.help import HelpMonitor
from lerobot_sirius.robots.episodic import EpisodicRobot
from lerobot_sirius.robots.robosuite_robot import RobosuiteRobot
from lerobot_sirius.teleop.config import make_gated_teleoperator
from lerobot_sirius.teleop.gated import EpisodeEvent, GatedTeleoperator, OperatorCommand
from lerobot_sirius.teleop.kinematics import EE_ACTION_FEATURE, EE_ACTION_FEATURES, EndEffectorOnJoints

OUTCOME_FEATURES: dict[str, dict] = {
    "next.reward": {"dtype": "float32", "shape": (1,), "names": None},
    "next.done": {"dtype": "bool", "shape": (1,), "names": None},
    SUCCESS_FEATURE: {"dtype": "bool", "shape": (1,), "names": None},
}
HANDOVER_FEATURES: dict[str, dict] = {HANDOVER_FEATURE: {"dtype": "bool", "shape": (1,), "names": None}}
# Episode end reasons that keep the episode; "rerecord" and "interrupt" discard it.
SAVED_REASONS = ("success", "failure", "horizon", "operator_end", "stop")
# An attempt a fleet's clock ran out on (``--fleet.horizon_frames``): discarded, and the session ends.
CLOCK_REASON = "clock"
KEYBOARD_BINDINGS = {
    "right arrow": "end the episode (saved)",
    "left arrow": "re-record the episode (discarded)",
    "esc": "save the episode and stop",
}
SIGNAL_EXIT_CODES = {"SIGINT": 130, "SIGTERM": 143}


def make_robot(cfg: RecordConfig) -> Robot:
    """The robot: a robosuite-backed one for ``--env.type=robosuite``, else LeRobot's factory."""
    if cfg.env is not None:
        if not isinstance(cfg.env, RobosuiteEnvConfig):
            raise SiriusDataError(f"--env.type={cfg.env.type}: record supports --env.type=robosuite")
        if cfg.env.fps != cfg.dataset.fps:
            raise SiriusDataError(f"--env.fps={cfg.env.fps} and --dataset.fps={cfg.dataset.fps} must agree")
        return RobosuiteRobot.from_gym(cfg.env)
    with device_errors(device_label("--robot", cfg.robot)):
        return make_robot_from_config(cfg.robot)


def records_handover(cfg: RecordConfig) -> bool:
    """Whether the operator's frames carry the ``handover`` flag (leader arms)."""
    return bool(getattr(type(cfg.teleop), "records_handover", False))


def robot_features(
    robot: Robot, use_video: bool, handover: bool = False, ee: bool = False, help_request: bool = False
) -> dict[str, dict]:
    """Dataset features of what the robot observes and does, plus reward, done and success (and the
    ``handover`` flag with a leader arm, ``action.ee`` with an end-effector device on joints, the
    ``help_request`` flag with a risk predictor)."""
    if isinstance(robot, EpisodicRobot):
        features = {k: dict(ft) for k, ft in robot.dataset_features.items()}
    else:
        features = combine_feature_dicts(
            hw_to_dataset_features(robot.observation_features, OBS_STR, use_video),
            hw_to_dataset_features(robot.action_features, ACTION, use_video),
        )
    for ft in features.values():
        if ft["dtype"] == "video" and not use_video:
            ft["dtype"] = "image"
    extra = {
        **(HANDOVER_FEATURES if handover else {}),
        **(EE_ACTION_FEATURES if ee else {}),
        **(HELP_FEATURES if help_request else {}),
    }
    return {**features, **OUTCOME_FEATURES, **extra}


def check_teleop_actions(teleop: GatedTeleoperator, action_names: list[str]) -> None:
    """The operator must produce the robot's action vector; name the entries that differ."""
    produced = list(teleop.action_features)
    if produced != action_names:
        raise SiriusDataError(
            f"--teleop.type={teleop.name} produces action {produced}, the robot expects {action_names}"
        )


def make_teleop(cfg: RecordConfig, robot: Robot, features: dict[str, dict]) -> GatedTeleoperator:
    """Build and connect the operator; a simulated one is pointed at the robot's task and environment."""
    teleop_cfg = cfg.teleop
    task = getattr(robot.config, "task", None)
    if task is not None and getattr(teleop_cfg, "task", task) != task:
        logging.info("--teleop.task set to the robot's task %s", task)
        teleop_cfg.task = task
    device = device_label("--teleop", teleop_cfg)
    with device_errors(device):
        teleop = make_gated_teleoperator(teleop_cfg)
    if cfg.kinematics.enabled:
        teleop = EndEffectorOnJoints(teleop, cfg.kinematics)
    teleop.observe_features(features)
    if hasattr(teleop, "attach"):
        if not isinstance(robot, EpisodicRobot):
            raise SiriusDataError(
                f"--teleop.type={teleop_cfg.type} needs a simulated robot (--env.type=robosuite or "
                "--robot.type=robosuite_sim)"
            )
        teleop.attach(robot.env)
    with device_errors(device):
        teleop.connect()
    return teleop


def choose_action(
    command: OperatorCommand, proposal: np.ndarray | None, teleop: GatedTeleoperator, names: list[str]
) -> tuple[np.ndarray, DataClass]:
    """The executed action and the frame's class."""
    if proposal is None:
        if command.active and command.action is not None:
            return np.asarray(command.action, dtype=np.float32), DataClass.DEMO
        held = teleop.get_action()
        return np.array([held[n] for n in names], dtype=np.float32), DataClass.DEMO
    if command.active:
        if command.action is None:
            raise SiriusDataError(f"--teleop.type={teleop.name}: took control without giving an action")
        return np.asarray(command.action, dtype=np.float32), DataClass.INTV
    return proposal, DataClass.ROBOT


def sent_action(sent: Any, names: list[str], chosen: np.ndarray) -> np.ndarray:
    """The action the robot reports it sent (LeRobot's arms clip goals to ``max_relative_target``), so
    that the dataset holds the command that was executed; ``chosen`` where the robot reports none."""
    if isinstance(sent, dict) and all(n in sent for n in names):
        return np.array([sent[n] for n in names], dtype=np.float32)
    return chosen


def torque_off(robot: Robot) -> None:
    """Emergency stop: disable the motors' torque where the robot has a motor bus, then disconnect."""
    bus = getattr(robot, "bus", None)
    if bus is not None and robot.is_connected:
        bus.disable_torque()
    if robot.is_connected:
        robot.disconnect()


class EpisodeSink(Protocol):
    """Where a session's frames go: the round dataset's writer, or a worker's episode buffer."""

    @property
    def num_episodes(self) -> int: ...

    def add(self, frame: dict, data_class: DataClass) -> None: ...

    def close(self) -> None: ...


@dataclass
class EpisodeOutcome:
    reason: str
    frames: int
    intv_frames: int
    success: bool
    # Requests raised by the risk predictor, and frames the operator watched.
    help_requests: int = 0
    attended_frames: int = 0
    # The simulated operator's trace of the episode (what it saw and did), where it keeps one.
    operator: dict | None = None
    # In a fleet (recording/fleet.py): the robot that made the attempt, and the frames it wanted an
    # operator while none was free.
    robot: int | None = None
    waited_frames: int = 0

    @property
    def missed(self) -> bool:
        """A failure in which the operator never stepped in (it did not see it coming)."""
        return not self.success and self.intv_frames == 0

    def record(self) -> dict:
        """How the attempt ended, as ``--outcomes_log`` holds it (less the session's own fields)."""
        record = {
            "success": bool(self.success),
            "reason": self.reason,
            "frames": self.frames,
            "intv_frames": self.intv_frames,
            "help_requests": self.help_requests,
            "attended_frames": self.attended_frames,
            "missed_failure": self.reason in SAVED_REASONS and self.missed,
        }
        if self.robot is not None:
            record.update(robot=self.robot, waited_frames=self.waited_frames)
        return record


@dataclass
class Session:
    """What one recording session holds while it runs."""

    cfg: RecordConfig
    robot: Robot
    teleop: GatedTeleoperator
    policy: LoadedPolicy | None
    writer: RoundWriter | EpisodeSink
    features: dict[str, dict]
    task: str
    rate: RateKeeper
    view: LiveView
    interrupts: InterruptGuard
    keys: dict[str, bool] = field(default_factory=dict)
    help: HelpMonitor | None = None
    step: int = 0
    # Episodes attempted so far in this dataset (saved, dropped as failed, or re-recorded); episode
    # attempt ``a`` resets the world with seed ``cfg.seed + a``.
    attempts: int = 0
    # Where attempts dropped as failed go (``--dataset.dropped_root``), if anywhere.
    dropped: RoundWriter | None = None

    def log_outcome(self, outcome: EpisodeOutcome, saved: bool) -> None:
        """One JSON line per finished attempt in ``--outcomes_log`` (with the operator's trace)."""
        if self.cfg.outcomes_log is None:
            return
        record = {
            "attempt": self.attempts,
            "seed": self.cfg.seed + self.attempts,
            "saved": saved,
            **outcome.record(),
            "policy": None if self.policy is None else str(self.policy.path),
        }
        if outcome.operator is not None:
            record["operator"] = outcome.operator
        path = Path(self.cfg.outcomes_log)
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "a") as f:
            f.write(json.dumps(record) + "\n")

    @property
    def episodic(self) -> bool:
        return isinstance(self.robot, EpisodicRobot)

    @property
    def action_names(self) -> list[str]:
        return list(self.features[ACTION]["names"])

    def horizon(self) -> int:
        if self.episodic:
            return int(self.robot.horizon)
        return round(self.cfg.dataset.episode_time_s * self.cfg.dataset.fps)

    def key_events(self) -> set[str]:
        """Consume LeRobot keyboard-listener flags (arrows, esc)."""
        fired = {k for k, v in self.keys.items() if v}
        for k in fired:
            self.keys[k] = False
        return fired


def end_reason(s: Session, events: set[EpisodeEvent], keys: set[str], streak: int, last: bool) -> str | None:
    """Why the episode ends after this step (None: it goes on); interrupts and the operator come first."""
    if s.interrupts.requested:
        return "interrupt"
    if EpisodeEvent.ESTOP in events:
        return "estop"
    if EpisodeEvent.STOP in events or "stop_recording" in keys:
        return "stop"
    if EpisodeEvent.RERECORD in events or "rerecord_episode" in keys:
        return "rerecord"
    if EpisodeEvent.FAILURE in events:
        return "failure"
    if EpisodeEvent.SUCCESS in events or streak >= s.cfg.episode.success_hold_frames:
        return "success"
    if "exit_early" in keys:
        return "operator_end"
    return "horizon" if last else None


def run_episode(s: Session, episode: int) -> EpisodeOutcome:
    """Run one episode into the dataset's buffer (saving is the caller's decision)."""
    frames = episode_frames(s, episode)
    while True:
        try:
            next(frames)
        except StopIteration as done:
            return done.value


def episode_frames(s: Session, episode: int) -> Generator[None, None, EpisodeOutcome]:
    """One episode, paused at every frame once the robot has scored its risk and before the operator
    decides; a fleet (recording/fleet.py) steps several of these in lock-step and allots its operators
    at the pause. Returns the episode's outcome."""
    seed = s.cfg.seed + s.attempts
    if s.episodic:
        s.robot.reset_episode(seed)
    s.teleop.reset_episode(seed)
    if s.policy is not None:
        s.policy.reset(seed)
    if s.help is not None:
        s.help.reset()
    horizon, streak, intv, any_success, attended = s.horizon(), 0, 0, False, 0
    operator_active, proposal = False, None
    for t in range(horizon):
        s.rate.start_step()
        with s.rate.phase("robot"):
            observation = s.robot.get_observation()
        with s.rate.phase("record"):
            obs_frame = build_dataset_frame(s.features, observation, OBS_STR)
        if s.policy is not None and (s.policy.recurrent or not operator_active):
            with s.rate.phase("policy"):
                proposal = s.policy.propose(obs_frame, s.task, s.robot.robot_type)
        requested = False
        if s.help is not None:
            with s.rate.phase("policy"):
                requested = s.help.step(obs_frame, s.attempts, t)
            s.teleop.on_help_request(requested)
        yield
        with s.rate.phase("operator"):
            command = s.teleop.gate(obs_frame, proposal)
        attended += s.teleop.attending
        if s.policy is not None and command.active != operator_active:
            operator_active = command.active
            with s.rate.phase("policy"):
                if operator_active:
                    s.policy.on_takeover()
                elif not s.policy.recurrent:  # handed back: one plan, from this observation
                    proposal = s.policy.propose(obs_frame, s.task, s.robot.robot_type)
        action, data_class = choose_action(command, proposal, s.teleop, s.action_names)
        with s.rate.phase("robot"):
            sent = s.robot.send_action(dict(zip(s.action_names, action.tolist(), strict=True)))
        action = sent_action(sent, s.action_names, action)
        reward, success = (s.robot.last_reward, s.robot.last_success) if s.episodic else (0.0, False)
        streak = streak + 1 if success else 0
        any_success |= success
        intv += data_class == DataClass.INTV
        with s.rate.phase("operator"):
            reason = end_reason(s, s.teleop.episode_events(), s.key_events(), streak, t == horizon - 1)
        if s.cfg.judge_only and data_class == DataClass.INTV and reason not in ("interrupt", "estop"):
            reason = "failure"  # the person had to step in: the policy did not do the task alone
        with s.rate.phase("record"):
            frame = {
                **obs_frame,
                ACTION: action,
                "next.reward": np.array([reward], dtype=np.float32),
                "next.done": np.array([reason is not None]),
                SUCCESS_FEATURE: np.array([success]),
                "task": s.task,
            }
            if HANDOVER_FEATURE in s.features:
                frame[HANDOVER_FEATURE] = np.array([command.handover])
            if HELP_REQUEST_FEATURE in s.features:
                frame[HELP_REQUEST_FEATURE] = np.array([requested])
            if EE_ACTION_FEATURE in s.features:
                ee = command.ee_action if data_class != DataClass.ROBOT else None
                frame[EE_ACTION_FEATURE] = np.zeros(len(ACTION_NAMES), np.float32) if ee is None else ee
            s.writer.add(frame, data_class)
            s.view.log_step(s.step, episode, obs_frame, action, data_class, intv)
            if s.help is not None:
                s.view.log_help(s.help.last_risk, requested, s.help.onset)
        s.step += 1
        s.rate.end_step()
        if reason is not None:
            solved = reason == "success" or (any_success and reason != "failure")
            requests = 0 if s.help is None else s.help.requests
            trace = getattr(s.teleop, "trace", None)
            operator = trace().to_dict() if callable(trace) else None
            return EpisodeOutcome(reason, t + 1, intv, solved, requests, attended, operator)
    raise SiriusDataError(f"episode horizon must be at least 1 step, got {horizon}")


def wait_for_reset(s: Session) -> None:
    """Real robots: give the operator ``--dataset.reset_time_s`` to reset the scene (right arrow skips)."""
    if s.episodic:
        return
    print(f"Reset the scene: {s.cfg.dataset.reset_time_s:g} s (right arrow to skip)")
    deadline = time.monotonic() + s.cfg.dataset.reset_time_s
    while time.monotonic() < deadline and not s.interrupts.requested:
        if "exit_early" in s.key_events():
            return
        time.sleep(1.0 / s.cfg.dataset.fps)


def previous_attempts(cfg: RecordConfig, writer: RoundWriter | EpisodeSink) -> int:
    """Attempts made before this session: lines of ``--outcomes_log``, else the saved episodes.

    An attempt is logged as saved just before its episode is written; a kill during that write
    leaves a line for an episode the dataset does not hold. Such trailing lines are removed, so the
    attempt is made again with the same seed.
    """
    log = None if cfg.outcomes_log is None else Path(cfg.outcomes_log)
    if log is None or not log.is_file():
        return writer.num_episodes
    lines = [line for line in log.read_text().splitlines() if line.strip()]
    saved = [i for i, line in enumerate(lines) if json.loads(line)["saved"]]
    if len(saved) > writer.num_episodes:
        lines = lines[: saved[writer.num_episodes]]
        tmp = log.with_name(f".{log.name}.tmp")
        tmp.write_text("".join(f"{line}\n" for line in lines))
        tmp.replace(log)
    return len(lines)


def round_intv_frames(root: Path, round_index: int) -> int:
    """INTV frames already in the dataset for this round (non-zero when resuming)."""
    try:
        labels = read_labels(root)
    except SiriusDataError:
        return 0
    return int(np.count_nonzero((labels.round == round_index) & (labels.data_class == DataClass.INTV)))


def episode_task(cfg: RecordConfig, robot: Robot) -> str:
    """``--dataset.single_task``, else the simulated task's description."""
    if cfg.dataset.single_task:
        return cfg.dataset.single_task
    if isinstance(robot, EpisodicRobot):
        return getattr(robot.env.unwrapped, "task_description", "")
    raise SiriusDataError("give --dataset.single_task='...' (what the robot is asked to do)")


def session_keys(teleop: GatedTeleoperator) -> tuple[Any, dict[str, bool]]:
    """LeRobot's keyboard listener (arrows, esc) where the person is at a keyboard and a display exists.

    LeRobot's own headless probe prints a full pynput traceback; without a display we say so in one
    line instead, and the session is stopped with Ctrl-C.
    """
    keys = {"exit_early": False, "rerecord_episode": False, "stop_recording": False}
    if not teleop.wants_session_keys:
        return None, keys
    if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
        print("no display (DISPLAY is unset): the arrow and esc keys are off; Ctrl-C stops the session")
        return None, keys
    return keyboard_listener(teleop.reserved_keys())


def print_bindings(teleop: GatedTeleoperator, keyboard: bool) -> None:
    """The controls, for a person at the robot; a command that prints its own progress leaves out a
    list that would only say Ctrl-C (a simulated operator has no controls of its own)."""
    bindings = {**teleop.bindings(), **(KEYBOARD_BINDINGS if keyboard else {})}
    if not bindings and is_quiet():
        return
    bindings["Ctrl-C / SIGTERM"] = "stop now (the episode in progress is discarded)"
    width = max(map(len, bindings))
    print("Controls:\n" + "\n".join(f"  {k:<{width}}  {v}" for k, v in bindings.items()))


def summarize(s: Session, saved: list[int], stopped_by: str, discarded: int, successes: int) -> dict:
    counts = np.zeros(NUM_CLASSES, dtype=np.int64)
    if saved:
        labels = read_labels(s.writer.root).in_episodes(saved)
        counts = np.bincount(labels.data_class, minlength=NUM_CLASSES)
    return {
        "root": str(s.writer.root),
        "mode": "deployment" if s.policy is not None else "demonstration",
        "round": s.writer.round_index,
        "episodes_saved": len(saved),
        "episode_indices": saved,
        "frames": int(counts.sum()),
        "class_counts": dict(zip(CLASS_LABELS, counts.tolist(), strict=True)),
        "successes": successes,
        "discarded": discarded,
        "stopped_by": stopped_by,
        "policy": None if s.policy is None else str(s.policy.path),
        **s.rate.summary(),
    }


def next_attempt(s: Session) -> EpisodeOutcome:
    """Run attempt ``s.attempts`` in this process, its frames into the writer's buffer."""
    return run_episode(s, s.writer.num_episodes)


def record_episodes(s: Session, attempt: Callable[[Session], EpisodeOutcome] = next_attempt) -> dict:
    """Record until ``num_episodes`` are saved, the stop rule fires, or the operator or a signal stops.

    ``attempt`` makes attempt ``s.attempts`` and leaves its frames in the writer's buffer: by default
    here, or taken from a worker process (recording/parallel.py); the rules below are the same.
    """
    cfg = s.cfg
    saved: list[int] = []
    discarded = dropped = successes = 0
    attempts = {"attempted_frames": 0, "attended_frames": 0, "help_requests": 0, "missed_failures": 0}
    save_s = 0.0
    intv_total = round_intv_frames(s.writer.root, s.writer.round_index)
    stopped_by = "num_episodes"
    progress = tqdm(total=cfg.dataset.num_episodes, desc=f"round {s.writer.round_index}", unit="episode")
    while len(saved) < cfg.dataset.num_episodes:
        outcome = attempt(s)
        if outcome.reason in ("interrupt", CLOCK_REASON):
            s.writer.discard()
            discarded += 1
            clock = outcome.reason == CLOCK_REASON
            stopped_by = "fleet.horizon_frames" if clock else s.interrupts.signal_name or "interrupt"
            break
        if outcome.reason == "estop":
            s.writer.discard()
            torque_off(s.robot)
            print("emergency stop: torque off; the episode in progress was dropped, saved episodes are kept")
            discarded += 1
            stopped_by = "estop"
            break
        keep = outcome.reason in SAVED_REASONS and (outcome.success or cfg.dataset.keep_failed)
        s.log_outcome(outcome, saved=keep)
        if outcome.reason in SAVED_REASONS:
            attempts["attempted_frames"] += outcome.frames
            attempts["attended_frames"] += outcome.attended_frames
            attempts["help_requests"] += outcome.help_requests
            attempts["missed_failures"] += outcome.missed
        s.attempts += 1
        if not keep:
            if outcome.reason in SAVED_REASONS and s.dropped is not None:
                s.writer.divert(s.dropped)
            else:
                s.writer.discard()
            if outcome.reason in SAVED_REASONS:
                dropped += 1
                if dropped > cfg.dataset.num_episodes:
                    stopped_by = "too_many_failures"
                    break
            else:
                discarded += 1
            wait_for_reset(s)
            continue
        if outcome.reason in ("success", "failure"):
            s.writer.mark_outcome(outcome.reason == "success")
        save_start = time.perf_counter()
        saved.append(s.writer.save())
        save_s += time.perf_counter() - save_start
        successes += outcome.success
        intv_total += outcome.intv_frames
        progress.update(1)
        rate = {"hz": f"{s.rate.achieved_hz():.1f}"} if s.rate.steps else {}  # none: workers stepped
        progress.set_postfix(intv_frames=intv_total, success=successes, **rate)
        if s.interrupts.requested:
            stopped_by = s.interrupts.signal_name
            break
        if outcome.reason == "stop":
            stopped_by = "operator"
            break
        if cfg.stop.intv_frames is not None and intv_total >= cfg.stop.intv_frames:
            stopped_by = "stop.intv_frames"
            break
        if len(saved) < cfg.dataset.num_episodes:
            wait_for_reset(s)
    progress.close()
    summary = summarize(s, saved, stopped_by, discarded, successes)
    summary["dropped_failed"] = dropped
    summary["round_intv_frames"] = intv_total
    summary["save_ms_per_episode"] = 1e3 * save_s / max(len(saved), 1)
    summary["attempts"] = attempts
    return summary


def open_dropped(cfg: RecordConfig, features: dict[str, dict], robot_type: str) -> RoundWriter | None:
    """The dataset of ``--dataset.dropped_root``, created or appended to, with the round's features."""
    root = cfg.dataset.dropped_root
    if root is None:
        return None
    if Path(root).exists() and killed_in_creation(Path(root)):
        shutil.rmtree(root)
    name = f"{cfg.dataset.repo_id}_dropped"
    side = dataclasses.replace(cfg.dataset, root=root, repo_id=name, dropped_root=None, keep_failed=True)
    return RoundWriter.open(side, features, robot_type, resume=Path(root).exists())


@contextlib.contextmanager
def open_session(cfg: RecordConfig, buffer: EpisodeSink | None = None) -> Iterator[Session]:
    """The robot, operator, policy and writer of one session, connected, and closed again afterwards.

    With ``buffer`` (a worker process of a parallel recording) the frames go there instead of to the
    round dataset, signals are left to the parent, and no keyboard listener or bindings are set up.
    """
    policy = LoadedPolicy(cfg.policy.path, cfg.policy.device) if cfg.deployment else None
    help_monitor = HelpMonitor(cfg.risk) if cfg.risk.enabled else None
    robot = make_robot(cfg)
    handover, ee = records_handover(cfg), cfg.kinematics.enabled
    features = robot_features(robot, cfg.dataset.video, handover, ee, help_request=cfg.risk.stores_flag)
    if policy is not None:
        policy.check_features(features)
    if help_monitor is not None:
        help_monitor.check_features(features)
    if buffer is None:
        RoundWriter.check_target(cfg.dataset, features, cfg.resume)
    teleop = None
    listener = None
    writer = buffer
    dropped = None
    view = LiveView(cfg.display_data, cfg.display.save)
    try:
        with device_errors(device_label("--robot", robot.config)):
            robot.connect()
        teleop = make_teleop(cfg, robot, features)
        check_teleop_actions(teleop, list(features[ACTION]["names"]))
        if buffer is None:
            writer = RoundWriter.open(cfg.dataset, features, robot.name, cfg.resume)
            dropped = open_dropped(cfg, features, robot.name)
            writer.copy_frames = dropped is not None
            listener, keys = session_keys(teleop)
            print_bindings(teleop, keyboard=listener is not None)
        else:
            keys = {}
        realtime = cfg.realtime if cfg.realtime is not None else cfg.teleop.type != SIMULATED_TELEOP
        interrupts = InterruptGuard()
        with interrupts if buffer is None else contextlib.nullcontext():
            yield Session(
                cfg, robot, teleop, policy, writer, features, episode_task(cfg, robot),
                RateKeeper(cfg.dataset.fps, realtime), view, interrupts, keys, help_monitor,
                attempts=previous_attempts(cfg, writer), dropped=dropped,
            )  # fmt: skip
    finally:
        if writer is not None:
            writer.close()
        if dropped is not None:
            dropped.close()
        if listener is not None:
            listener.stop()
        if teleop is not None and teleop.is_connected:
            teleop.disconnect()
        if robot.is_connected:
            robot.disconnect()
        view.close()
