"""Simulated recording on several worker processes, saved exactly as a one-worker session saves it.

Attempt ``a`` of a session resets the world, the operator and the policy with seed ``--seed + a``
whichever process runs it, so its frames depend on its seed only. With ``--workers=N``, N worker
processes (``workers.worker_context``) each hold a session of their own (robot, simulated operator,
policy) and run the next attempts ahead of the parent, one each; the parent takes their results in
attempt order, puts each attempt's frames into the round dataset's buffer and applies the rules of
:func:`~lerobot_sirius.recording.loop.record_episodes` to it (drop a failed attempt, log it, stop at
``--dataset.num_episodes``, at ``--stop.intv_frames`` or after too many failures). Attempts finished
past the stopping point are thrown away. The dataset and the outcomes log are therefore the same for
any number of workers; only the wall time changes (docs/architecture.md, "Parallel recording").
"""

from __future__ import annotations

import dataclasses
import queue
import signal
from dataclasses import dataclass, field
from multiprocessing.queues import Queue
from types import TracebackType

import torch

from lerobot_sirius.console import console_mode, inherit_console
from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.recording.config import FleetConfig, RecordConfig
from lerobot_sirius.recording.loop import EpisodeOutcome, Session, open_session, record_episodes, run_episode
from lerobot_sirius.workers import worker_context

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


def _serve(cfg: RecordConfig, torch_threads: int, console: str, tasks: Queue, results: Queue) -> None:
    """A worker: open its session once, then run each attempt number it is given and send the result.

    It has the parent's console and the parent's torch thread count (the same count keeps the
    policy's arithmetic, hence its actions, identical to a one-worker session's). Ctrl-C is the
    parent's to handle; SIGTERM ends the worker at once (the parent terminates it when it is done).
    """
    inherit_console(console)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    torch.set_num_threads(torch_threads)
    buffer = EpisodeBuffer()
    with open_session(cfg, buffer) as session:
        while True:
            attempt = tasks.get()
            session.attempts = attempt
            buffer.frames = []
            try:
                outcome = run_episode(session, attempt)
            except Exception as error:  # sent to the parent, which raises it in order
                results.put((attempt, error))
                continue
            results.put((attempt, AttemptResult(outcome, buffer.frames)))


class AttemptPool:
    """Worker processes that run the attempts from the parent's current one on, one per worker."""

    def __init__(self, cfg: RecordConfig, first: int):
        context = worker_context()
        self.tasks, self.results = context.Queue(), context.Queue()
        args = (worker_config(cfg), torch.get_num_threads(), console_mode(), self.tasks, self.results)
        self.workers = [context.Process(target=_serve, args=args, daemon=True) for _ in range(cfg.workers)]
        for worker in self.workers:
            worker.start()
        self.next = first
        self.finished: dict[int, AttemptResult | Exception] = {}

    def __enter__(self) -> AttemptPool:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        for worker in self.workers:  # attempts past the stopping point are not needed
            worker.terminate()
        for worker in self.workers:
            worker.join()

    def take(self, s: Session) -> EpisodeOutcome:
        """Attempt ``s.attempts`` with its frames in the writer's buffer; an interrupt while waiting."""
        while self.next < s.attempts + len(self.workers):
            self.tasks.put(self.next)
            self.next += 1
        while s.attempts not in self.finished:
            if s.interrupts.requested:
                return EpisodeOutcome("interrupt", 0, 0, False)
            try:
                attempt, result = self.results.get(timeout=POLL_S)
            except queue.Empty:
                if not s.interrupts.requested:  # a signal to the process group also ends the workers
                    self.check_alive()
                continue
            self.finished[attempt] = result
        result = self.finished.pop(s.attempts)
        if isinstance(result, Exception):
            raise result
        for frame, data_class in result.frames:
            s.writer.add(frame, data_class)
        return result.outcome

    def check_alive(self) -> None:
        """A worker that died (killed, out of memory) would leave its attempt unanswered: say so."""
        for worker in self.workers:
            if not worker.is_alive():
                code = worker.exitcode
                raise SiriusDataError(f"a recording worker (pid {worker.pid}) exited with code {code}")


def record_in_parallel(cfg: RecordConfig) -> dict:
    """``record`` with ``--workers`` > 1: the parent's session writes, the workers' sessions run."""
    with open_session(cfg) as session, AttemptPool(cfg, session.attempts) as pool:
        return record_episodes(session, pool.take)
