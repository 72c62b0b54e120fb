"""Run a study's stages, ``--jobs`` at a time, each in its own spawned process with its own log.

A stage's marker (``<output_dir>/stages/<name>.json``, with the commit of the code that ran it) is
written by its worker once the job has returned, so a rerun skips exactly the finished stages; an
unfinished one resumes from its own outputs. A failed stage does not stop the others: the stages that
need it are skipped, the rest run, and the failures are named at the end, after the report of what
did finish.
SIGINT/SIGTERM stop every worker (``stop_workers``).
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import time
import traceback
from multiprocessing.connection import wait

from tqdm import tqdm

from lerobot_sirius.console import setup_console
from lerobot_sirius.rounds.layout import RunLayout
from lerobot_sirius.rounds.pipeline import stop_workers
from lerobot_sirius.stopping import EXIT_CODES, Interrupted, worker_signals
from lerobot_sirius.study.config import StudyConfig
from lerobot_sirius.study.jobs import run_stage
from lerobot_sirius.study.plan import Stage, StudyLayout
from lerobot_sirius.study.report import commit


def _worker(cfg: StudyConfig, stage: Stage) -> None:
    """A spawned stage: output to its log, marker on success, the signal's exit code when stopped."""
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
        sys.exit(stop.exit_code)
    except BaseException:
        traceback.print_exc()
        sys.exit(1)
    info = {**info, "wall_s": time.perf_counter() - start, "commit": commit()}
    RunLayout(cfg.output_dir).finish(stage.name, info, [])
    print(f"=== finished in {time.perf_counter() - start:.0f} s", flush=True)


def run_plan(cfg: StudyConfig, todo: list[Stage]) -> str | None:
    """Run every stage of ``todo`` once its dependencies have finished; returns what failed (None when
    every stage finished)."""
    markers, layout = RunLayout(cfg.output_dir), StudyLayout(cfg.output_dir)
    pending = list(todo)
    context = multiprocessing.get_context("spawn")
    running: dict = {}
    failed: list[str] = []
    skipped: list[str] = []
    bar = tqdm(total=len(todo), desc="study stages", unit="stage")
    try:
        while pending or running:
            for stage in [s for s in pending if set(s.deps) & set(failed + skipped)]:
                pending.remove(stage)
                skipped.append(stage.name)
                bar.write(f"skipped {stage.name}: it needs {', '.join(stage.deps)}")
            ready = [s for s in pending if all(markers.done(d) for d in s.deps)]
            for stage in ready[: cfg.jobs - len(running)]:
                pending.remove(stage)
                proc = context.Process(target=_worker, args=(cfg, stage), name=stage.name)
                proc.start()
                running[proc.sentinel] = (proc, stage, time.perf_counter())
                bar.write(f"started {stage.name} (log {layout.log(stage.name)})")
            if not running:
                break
            for sentinel in wait(list(running)):
                proc, stage, start = running.pop(sentinel)
                proc.join()
                minutes = (time.perf_counter() - start) / 60
                if proc.exitcode in EXIT_CODES.values():
                    name = {code: n for n, code in EXIT_CODES.items()}[proc.exitcode]
                    raise Interrupted(name, stage.name)
                if proc.exitcode != 0 or not markers.done(stage.name):
                    failed.append(stage.name)
                    bar.write(f"FAILED  {stage.name} after {minutes:.1f} min: see {layout.log(stage.name)}")
                else:
                    bar.write(f"done    {stage.name} in {minutes:.1f} min")
                    bar.update(1)
    except Interrupted:
        stop_workers([proc for proc, _, _ in running.values()])
        raise
    finally:
        bar.close()
    if not (failed or skipped):
        return None
    return (
        f"stage(s) {failed} failed ({len(skipped)} skipped after them); their logs are in "
        f"{layout.root / 'logs'}; rerun the same command to resume"
    )
