"""A fleet in simulation: N robots side by side on one clock, M operators called by help requests.

Every robot is a session of its own (robot, policy, risk predictor, simulated operator) run in this
process. All robots step one frame at a time together; each frame, once every robot has scored its
risk, the allocator hands the free operators to the robots that want one (a help request, the
``--teleop.attention_frames`` after it, or an intervention in progress), highest predicted risk first;
robots that want one while every operator is busy wait in that queue and go on alone, unwatched. An
operator stays with its robot until the robot no longer wants it (Fleet-DAgger's setting of limited
supervisors; docs/risk.md, "A fleet"). With as many operators as robots nobody waits, and each
attempt is the one a single robot with an ``on_request`` operator would make.

Attempt ``a`` is seeded ``--seed + a`` as everywhere; a robot that finishes an attempt starts the next
unassigned one at once. Finished attempts are handed to the session's rules
(:func:`~lerobot_sirius.recording.loop.record_episodes`) in attempt order, as the worker pool does
(recording/parallel.py); attempts still running when the session stops are thrown away. What an
attempt does depends on the other robots (whether an operator was free), so a resumed fleet session
goes on with the next seeds but does not replay the stopped one's timing.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Generator
from dataclasses import dataclass, field
from enum import IntEnum
from pathlib import Path

import numpy as np

from lerobot_sirius.recording.config import Allocator, RecordConfig
from lerobot_sirius.recording.loop import (
    CLOCK_REASON,
    SAVED_REASONS,
    EpisodeOutcome,
    Session,
    episode_frames,
    open_session,
    record_episodes,
)
from lerobot_sirius.recording.parallel import AttemptResult, EpisodeBuffer, worker_config
from lerobot_sirius.teleop.simulated import SimulatedOperator


class RobotState(IntEnum):
    """What a robot of the fleet is doing at a frame (the timeline's codes)."""

    ALONE = 0  # no operator wanted
    WAITING = 1  # wants an operator, none is free
    WATCHED = 2  # an operator watches
    DRIVEN = 3  # the operator is in control
    RESETTING = 4  # an operator resets it after a failed attempt (``--fleet.reset_frames``)


@dataclass
class FleetRobot:
    """One robot of the fleet: its session, the attempt it is making, and whether it has an operator."""

    index: int
    session: Session
    buffer: EpisodeBuffer
    attempt: int = -1
    frames: Generator[None, None, EpisodeOutcome] | None = None
    assigned: bool = False
    waited: int = 0  # frames of the current attempt spent waiting for an operator
    asking_since: int | None = None  # clock frame since which it has wanted an operator
    assigned_at: int = 0  # clock frame at which its operator came
    reset_left: int = 0  # frames of a hard reset still to do (it waits for an operator until done)

    @property
    def operator(self) -> SimulatedOperator:
        return self.session.teleop

    @property
    def risk(self) -> float:
        return self.session.help.last_risk


@dataclass
class RobotTally:
    """What one robot's attempts added up to (from ``--outcomes_log`` records of finished attempts)."""

    attempts: int = 0
    successes: int = 0
    frames: int = 0
    attended_frames: int = 0
    intv_frames: int = 0
    help_requests: int = 0
    missed_failures: int = 0
    waited_frames: int = 0

    def add(self, record: dict) -> None:
        self.attempts += 1
        self.successes += bool(record["success"])
        self.frames += record["frames"]
        self.attended_frames += record["attended_frames"]
        self.intv_frames += record["intv_frames"]
        self.help_requests += record["help_requests"]
        self.missed_failures += bool(record["missed_failure"])
        self.waited_frames += record["waited_frames"]

    def rates(self) -> dict:
        """Team success and the operators' attention (frames watched per robot frame)."""
        return {
            "team_success_rate": self.successes / self.attempts if self.attempts else None,
            "attention": self.attended_frames / self.frames if self.frames else None,
        }


def rohe(successes: int, human_frames: int, operators: int, robots: int) -> float:
    """Return on human effort after Fleet-DAgger: successes per frame of human time (plus one, so that
    no effort gives a finite figure), scaled by operators / robots so fleets of other sizes compare."""
    return operators / robots * successes / (1 + human_frames)


def capacity(total: RobotTally, robots: int, operators: int) -> dict:
    """How many robots one operator can serve at most: one who drives a robot on a share r of its
    frames can drive at most 1 / r robots (``robots_per_operator_bound``), and one who watches on a
    share a can watch at most 1 / a (``watched_robots_per_operator_bound``); where N / M sits against
    the first says whether the fleet can keep up at all."""
    driven = total.intv_frames / total.frames if total.frames else None
    watched = total.attended_frames / total.frames if total.frames else None
    bound = 1 / driven if driven else None
    return {
        "robots_per_operator": robots / operators,
        "robots_per_operator_bound": bound,
        "watched_robots_per_operator_bound": 1 / watched if watched else None,
        "within_bound": None if bound is None else robots / operators <= bound,
    }


def fleet_metrics(records: list[dict], robots: int, operators: int) -> dict:
    """Per robot and for the fleet: team success, attention, waiting, missed failures and ROHE, from
    the records of the attempts that ended (saved or dropped; not re-recorded or interrupted ones),
    with the capacity bound of ``capacity``.

    ROHE is counted two ways: ``rohe`` over the frames an operator watched or drove (watching a
    robot that asked is effort too), and ``rohe_teleop`` over the driven (INTV) frames only, as
    Fleet-DAgger counts human time."""
    tallies = [RobotTally() for _ in range(robots)]
    for record in records:
        if record["reason"] in SAVED_REASONS:
            tallies[record["robot"]].add(record)
    total = RobotTally(**{k: sum(getattr(t, k) for t in tallies) for k in vars(RobotTally())})
    per_robot = [
        {
            "robot": i,
            **vars(t),
            **t.rates(),
            "rohe": rohe(t.successes, t.attended_frames, 1, 1),
            "rohe_teleop": rohe(t.successes, t.intv_frames, 1, 1),
        }
        for i, t in enumerate(tallies)
    ]
    return {
        "robots": robots,
        "operators": operators,
        **vars(total),
        **total.rates(),
        "rohe": rohe(total.successes, total.attended_frames, operators, robots),
        "rohe_teleop": rohe(total.successes, total.intv_frames, operators, robots),
        "capacity": capacity(total, robots, operators),
        "per_robot": per_robot,
    }


@dataclass
class Fleet:
    """The robots of a fleet session, stepped together; ``take`` is the session's attempt source."""

    cfg: RecordConfig
    robots: list[FleetRobot]
    next_attempt: int
    finished: dict[int, AttemptResult] = field(default_factory=dict)
    taken: list[dict] = field(default_factory=list)  # records of the attempts handed to the session
    timeline: list[list[int]] = field(default_factory=list)  # per frame, each robot's RobotState

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.cfg.seed)
        self.hard_resets = self.reset_frames = self.idle_frames = 0
        for robot in self.robots:
            self.start(robot)

    @property
    def operators(self) -> int:
        return self.cfg.fleet.operators

    def start(self, robot: FleetRobot) -> None:
        """Give ``robot`` the next attempt and run it to its first frame's allocation."""
        robot.attempt, self.next_attempt = self.next_attempt, self.next_attempt + 1
        robot.session.attempts, robot.buffer.frames = robot.attempt, []
        robot.assigned, robot.waited, robot.asking_since = False, 0, None
        robot.frames = episode_frames(robot.session, robot.attempt)
        self.advance(robot)

    def advance(self, robot: FleetRobot) -> None:
        """Run ``robot`` to its next frame's allocation; a finished attempt is kept and the next begun."""
        try:
            next(robot.frames)
        except StopIteration as done:
            outcome: EpisodeOutcome = done.value
            outcome.robot, outcome.waited_frames = robot.index, robot.waited
            self.finished[robot.attempt] = AttemptResult(outcome, robot.buffer.frames)
            failed = not outcome.success and outcome.reason in SAVED_REASONS
            if failed and self.cfg.fleet.reset_frames:
                robot.reset_left, robot.frames, robot.asking_since = self.cfg.fleet.reset_frames, None, None
                self.hard_resets += 1
            else:
                self.start(robot)

    @property
    def oracle(self) -> bool:
        return self.cfg.fleet.allocator == Allocator.ORACLE

    def wants(self, robot: FleetRobot) -> bool:
        """Whether ``robot`` wants an operator: for a hard reset, or because its operator would look
        (for the oracle: because the operator's own judgement finds it in trouble, or in control)."""
        if robot.reset_left > 0:
            return True
        return robot.operator.trouble_frames > 0 if self.oracle else robot.operator.wants_attention

    def allocate(self) -> None:
        """Release the operators nobody wants any more, then hand the free ones out in the order of
        ``--fleet.allocator``."""
        for robot in self.robots:
            wants = self.wants(robot)
            robot.assigned = robot.assigned and wants
            if not wants:
                robot.asking_since = None
            elif robot.asking_since is None:
                robot.asking_since = len(self.timeline)
        free = self.operators - sum(r.assigned for r in self.robots)
        queue = self.order([r for r in self.robots if self.wants(r) and not r.assigned])
        for robot in queue[:free]:
            self.give(robot)
        for robot in queue[free:]:
            victim = self.preemptable(robot)
            if victim is not None:
                victim.operator.release()
                victim.assigned = False
                self.give(robot)
        for robot in self.robots:
            if robot.reset_left == 0:
                waiting = self.wants(robot) and not robot.assigned
                judging = self.oracle or (waiting and self.cfg.fleet.judge_waiting)
                robot.operator.assign(robot.assigned, judging=judging)
                robot.waited += waiting

    def give(self, robot: FleetRobot) -> None:
        robot.assigned, robot.assigned_at = True, len(self.timeline)

    def preemptable(self, robot: FleetRobot) -> FleetRobot | None:
        """The least risky robot whose operator has stayed ``--fleet.min_intervention_frames`` and which
        is less risky than ``robot`` (None: no pre-emption, or nobody to take the operator from)."""
        least, clock = self.cfg.fleet.min_intervention_frames, len(self.timeline)
        if least is None or robot.reset_left:
            return None
        held = [r for r in self.robots if r.assigned and not r.reset_left and clock - r.assigned_at >= least]
        return min((r for r in held if r.risk < robot.risk), key=lambda r: (r.risk, r.index), default=None)

    def order(self, waiting: list[FleetRobot]) -> list[FleetRobot]:
        """The waiting robots in the order free operators go to them: robots stopped for a hard reset
        first (lowest robot number first), then the others by ``--fleet.allocator``."""
        resets = [r for r in waiting if r.reset_left]
        others = [r for r in waiting if not r.reset_left]
        if self.cfg.fleet.allocator == Allocator.FIFO:
            others = sorted(others, key=lambda r: (r.asking_since, r.index))
        elif self.cfg.fleet.allocator == Allocator.RANDOM:
            others = [others[i] for i in self.rng.permutation(len(others))]
        elif self.oracle:
            others = sorted(others, key=lambda r: (-r.operator.trouble_frames, r.index))
        else:
            others = sorted(others, key=lambda r: (-r.risk, r.index))
        return resets + others

    def state(self, robot: FleetRobot) -> RobotState:
        if robot.reset_left:
            return RobotState.RESETTING if robot.assigned else RobotState.WAITING
        if robot.operator.watch.active:
            return RobotState.DRIVEN
        if robot.assigned:
            return RobotState.WATCHED
        return RobotState.WAITING if self.wants(robot) else RobotState.ALONE

    def tick(self) -> None:
        """One frame of every robot."""
        self.allocate()
        self.timeline.append([int(self.state(r)) for r in self.robots])
        for robot in self.robots:
            self.idle_frames += robot.reset_left > 0
            if not robot.reset_left:
                self.advance(robot)
            elif robot.assigned:
                robot.reset_left -= 1
                self.reset_frames += 1
                if not robot.reset_left:
                    self.start(robot)

    def take(self, s: Session) -> EpisodeOutcome:
        """Attempt ``s.attempts`` with its frames in the writer's buffer; an interrupt while stepping."""
        while s.attempts not in self.finished:
            if s.interrupts.requested:
                return EpisodeOutcome("interrupt", 0, 0, False)
            if self.out_of_time():
                return EpisodeOutcome(CLOCK_REASON, 0, 0, False)
            self.tick()
        result = self.finished.pop(s.attempts)
        for frame, data_class in result.frames:
            s.writer.add(frame, data_class)
        self.taken.append(result.outcome.record())
        return result.outcome

    def out_of_time(self) -> bool:
        """Whether the fleet's clock has reached ``--fleet.horizon_frames``."""
        horizon = self.cfg.fleet.horizon_frames
        return horizon is not None and len(self.timeline) >= horizon

    def summary(self) -> dict:
        """``fleet_metrics`` of the attempts taken, how busy the operators were on the fleet's clock, the
        robots' idle time (frames stopped for a hard reset: waiting for an operator or being reset), and
        the throughput: successes of every attempt that ended on the clock, also those finished after an
        earlier one the clock cut (they are not saved: attempts are saved in order)."""
        metrics = fleet_metrics(self.taken, len(self.robots), self.operators)
        clock = len(self.timeline)
        busy = (metrics["attended_frames"] + self.reset_frames) / (self.operators * clock) if clock else None
        ended = [r.outcome for r in self.finished.values() if r.outcome.reason in SAVED_REASONS]
        throughput = metrics["successes"] + sum(o.success for o in ended)
        return {**metrics, "clock_frames": clock, "horizon_frames": self.cfg.fleet.horizon_frames,
                "operators_busy": busy, "throughput": throughput, "hard_resets": self.hard_resets,
                "reset_frames": self.reset_frames, "idle_robot_frames": self.idle_frames,
                "idle_share": self.idle_frames / (len(self.robots) * clock) if clock else None}  # fmt: skip

    def write_timeline(self, path: Path) -> None:
        """The per-frame states of every robot, as JSON (``--fleet.timeline``; codes: ``RobotState``)."""
        path.parent.mkdir(parents=True, exist_ok=True)
        codes = {s.name.lower(): int(s) for s in RobotState}
        path.write_text(json.dumps({"codes": codes, "robots": len(self.robots), "frames": self.timeline}))


def record_fleet(cfg: RecordConfig) -> dict:
    """``record`` with ``--fleet.robots`` > 1: the session writes, the fleet's robots run the attempts."""
    robot_cfg = worker_config(cfg)
    with open_session(cfg) as session, contextlib.ExitStack() as stack:
        robots = []
        for i in range(cfg.fleet.robots):
            buffer = EpisodeBuffer()
            robots.append(FleetRobot(i, stack.enter_context(open_session(robot_cfg, buffer)), buffer))
        fleet = Fleet(cfg, robots, next_attempt=session.attempts)
        summary = record_episodes(session, fleet.take)
        summary["fleet"] = fleet.summary()
        if cfg.fleet.timeline is not None:
            fleet.write_timeline(Path(cfg.fleet.timeline))
        return summary
