"""Simulated recording on several worker processes, saved exactly as a one-worker session saves it.

Attempt ``a`` of a session resets the world, the operator and the policy with seed ``--seed + a``
whichever process runs it, so its frames depend on its seed only. With ``--workers=N``, N worker
processes (actors of ``executor.local.LocalExecutor``) each hold a session of their own (robot,
simulated operator, policy) and run the next attempts ahead of the parent, one each; the parent takes
their results in attempt order, puts each attempt's frames into the round dataset's buffer and applies
the rules of :func:`~lerobot_sirius.recording.loop.record_episodes` to it (drop a failed attempt, log
it, stop at ``--dataset.num_episodes``, at ``--stop.intv_frames`` or after too many failures). Attempts
finished past the stopping point are thrown away. The dataset and the outcomes log are therefore the
same for any number of workers; only the wall time changes (docs/architecture.md, "Parallel recording").
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from types import TracebackType

from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.executor import Exit, Outcome
from lerobot_sirius.executor.local import LocalExecutor
from lerobot_sirius.recording.config import FleetConfig, RecordConfig
from lerobot_sirius.recording.loop import EpisodeOutcome, Session, open_session, record_episodes, run_episode

# How often the parent looks for a signal while it waits for the next attempt (seconds).
POLL_S = 0.2


@dataclass
class EpisodeBuffer:
    """A worker's sink for the session's frames: those of the attempt in progress."""

    frames: list[tuple[dict, DataClass]] = field(default_factory=list)

    @property
    def num_episodes(self) -> int:
        return 0

    def add(self, frame: dict, data_class: DataClass) -> None:
        self.frames.append((frame, data_class))

    def close(self) -> None:
        self.frames = []


@dataclass
class AttemptResult:
    """One attempt as a worker ran it: how it ended and its frames with their classes."""

    outcome: EpisodeOutcome
    frames: list[tuple[dict, DataClass]]


def worker_config(cfg: RecordConfig) -> RecordConfig:
    """A worker's (or a fleet robot's) session: one robot, no outcomes log or dataset of its own (the
    parent keeps them)."""
    return dataclasses.replace(cfg, workers=1, outcomes_log=None, resume=False, fleet=FleetConfig())


class AttemptWorker:
    """An executor actor: one session (robot, simulated operator, policy) whose frames go to a buffer,
    opened once, running each attempt number it is given. It has the parent's torch thread count
    (``executor.worker.WorkerSettings``), which keeps the policy's arithmetic, hence its actions,
    identical to a one-worker session's."""

    def __init__(self, cfg: RecordConfig):
        self.buffer = EpisodeBuffer()
        self.session = open_session(cfg, self.buffer)
        self.s = self.session.__enter__()

    def run(self, attempt: int) -> AttemptResult:
        self.s.attempts = attempt
        self.buffer.frames = []
        outcome = run_episode(self.s, attempt)
        return AttemptResult(outcome, self.buffer.frames)


class AttemptPool:
    """Worker processes that run the attempts from the parent's current one on, one per worker."""

    def __init__(self, cfg: RecordConfig, first: int):
        self.executor = LocalExecutor()
        self.workers = [
            self.executor.actor(AttemptWorker, (worker_config(cfg),), name=f"recording worker {i}")
            for i in range(cfg.workers)
        ]
        self.idle = list(self.workers)
        self.running: dict = {}
        self.next = first
        self.finished: dict[int, Outcome] = {}

    def __enter__(self) -> AttemptPool:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.executor.stop(self.workers)  # attempts past the stopping point are not needed

    def take(self, s: Session) -> EpisodeOutcome:
        """Attempt ``s.attempts`` with its frames in the writer's buffer; an interrupt while waiting."""
        while self.idle and self.next < s.attempts + len(self.workers):
            worker = self.idle.pop(0)
            self.running[self.executor.call(worker, "run", self.next)] = (self.next, worker)
            self.next += 1
        while s.attempts not in self.finished:
            if s.interrupts.requested:
                return EpisodeOutcome("interrupt", 0, 0, False)
            for handle, outcome in self.executor.wait(list(self.running), timeout=POLL_S):
                attempt, worker = self.running.pop(handle)
                self.finished[attempt] = outcome
                self.idle.append(worker)
        return self.result(self.finished.pop(s.attempts), s)

    def result(self, outcome: Outcome, s: Session) -> EpisodeOutcome:
        """A finished attempt's frames into the writer's buffer; a failed one raised, a lost one named."""
        if outcome.exit is Exit.FAILED:
            raise outcome.exception or SiriusDataError(outcome.error)
        if outcome.exit is not Exit.FINISHED:
            if s.interrupts.requested:  # a signal to the process group also ends the workers
                return EpisodeOutcome("interrupt", 0, 0, False)
            raise SiriusDataError(f"a recording worker did not finish attempt {s.attempts}: {outcome.error}")
        for frame, data_class in outcome.value.frames:
            s.writer.add(frame, data_class)
        return outcome.value.outcome


def record_in_parallel(cfg: RecordConfig) -> dict:
    """``record`` with ``--workers`` > 1: the parent's session writes, the workers' sessions run."""
    with open_session(cfg) as session, AttemptPool(cfg, session.attempts) as pool:
        return record_episodes(session, pool.take)
