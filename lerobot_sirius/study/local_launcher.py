"""The local launcher: a study's stages, ``--jobs`` at a time, each in its own worker process.

Each stage writes its own log; its marker (``<output_dir>/stages/<name>.json``, with the commit of the
code that ran it) is written by the stage's process once the job has returned, so a rerun skips
exactly the finished stages and an unfinished one resumes from its own outputs. The order is
``study/ordering.py``'s; SIGINT/SIGTERM stop every worker (``stop_workers``).
"""

from __future__ import annotations

import os
import sys
import time
import traceback
from multiprocessing.connection import wait

from lerobot_sirius.console import setup_console
from lerobot_sirius.rounds.layout import RunLayout
from lerobot_sirius.rounds.pipeline import stop_workers
from lerobot_sirius.stopping import Interrupted, worker_signals
from lerobot_sirius.study.config import StudyConfig
from lerobot_sirius.study.jobs import run_stage
from lerobot_sirius.study.plan import Stage, StudyLayout
from lerobot_sirius.study.provenance import commit, machine
from lerobot_sirius.workers import worker_context


def run_logged(cfg: StudyConfig, stage: Stage) -> int:
    """Run one stage in this (worker) process, its output in its log and its marker written on success;
    returns the exit code (0, 1 on an error, the signal's code when stopped)."""
    worker_signals()
    log = StudyLayout(cfg.output_dir).log(stage.name)
    log.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    setup_console(False)
    print(f"=== {time.strftime('%Y-%m-%d %H:%M:%S')} {stage.describe()}", flush=True)
    start = time.perf_counter()
    try:
        info = run_stage(cfg, stage)
    except Interrupted as stop:
        print(f"=== stopped: {stop}", flush=True)
        return stop.exit_code
    except BaseException:
        traceback.print_exc()
        sys.stderr.flush()
        return 1
    info = {**info, "wall_s": time.perf_counter() - start, "commit": commit(), "machine": machine()}
    RunLayout(cfg.output_dir).finish(stage.name, info, [])
    print(f"=== finished in {time.perf_counter() - start:.0f} s", flush=True)
    return 0


def _worker(cfg: StudyConfig, stage: Stage) -> None:
    sys.exit(run_logged(cfg, stage))


class LocalLauncher:
    """Stages in worker processes on this machine, ``cfg.jobs`` at a time."""

    def __init__(self, cfg: StudyConfig):
        self.cfg = cfg
        self.capacity: int | None = cfg.jobs
        self.context = worker_context()
        self.running: dict = {}

    def start(self, stage: Stage) -> None:
        proc = self.context.Process(target=_worker, args=(self.cfg, stage), name=stage.name)
        proc.start()
        self.running[proc.sentinel] = (proc, stage)

    def wait(self) -> list[tuple[Stage, int]]:
        ended = []
        for sentinel in wait(list(self.running)):
            proc, stage = self.running.pop(sentinel)
            proc.join()
            ended.append((stage, proc.exitcode))
        return ended

    def stop(self) -> None:
        stop_workers([proc for proc, _ in self.running.values()])
