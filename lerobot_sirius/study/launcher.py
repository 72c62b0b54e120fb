"""A study's stages on an executor: worker processes of this machine, or Ray tasks on a cluster.

Each stage runs in a process of its own and writes its own log. What it reports (its figures, wall
time, commit and machine) comes back through the executor, and the driver writes it as the stage's
marker (``<output_dir>/stages/<name>.json``) on its own disk, so no node waits for another's file to
appear on a shared file system; a rerun skips exactly the finished stages and an unfinished one
resumes from its own outputs. The order is ``study/ordering.py``'s. Locally ``--jobs`` stages run at
once; on Ray each asks for the CPUs and GPUs its config needs and Ray places it (``--jobs`` does not
cap them). The stages meet through the output folder, which every node then sees at the same path,
or through ``--storage`` (``study/storage.py``), which needs no shared disk (docs/study.md, "On a
cluster").
"""

from __future__ import annotations

import copy
import json
import os
import sys
import time
import traceback
from dataclasses import dataclass

from lerobot_sirius.console import setup_console
from lerobot_sirius.executor import FAILED_EXIT_CODE, Executor, Exit, Handle, Resources
from lerobot_sirius.executor.ray_engine import assigned_gpus
from lerobot_sirius.rounds.config import Method
from lerobot_sirius.rounds.layout import RunLayout
from lerobot_sirius.stopping import Interrupted
from lerobot_sirius.study.config import StudyConfig
from lerobot_sirius.study.jobs import run_stage
from lerobot_sirius.study.plan import Stage, StudyLayout
from lerobot_sirius.study.provenance import commit, machine
from lerobot_sirius.study.storage import StageStorage, fetch_inputs, node_config, put_inputs, stages_by_name


@dataclass
class StageReport:
    """How a stage ended (0, 1 on an error, the signal's code when stopped) and, when it finished, what
    its marker holds."""

    code: int
    info: dict | None = None


def run_logged(cfg: StudyConfig, stage: Stage) -> StageReport:
    """Run one stage in this (worker) process with its output in its log; with ``--storage``, in this
    node's working copy, its inputs fetched first and its folder and log put there after, however it
    ended."""
    cfg = node_config(cfg)
    report = run_reporting(cfg, stage)
    if cfg.storage is not None:
        StageStorage(cfg.storage, cfg.output_dir).put(stage)
    return report


def run_reporting(cfg: StudyConfig, stage: Stage) -> StageReport:
    """Run one stage here with its output in its log; how it ended."""
    log = StudyLayout(cfg.output_dir).log(stage.name)
    log.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    setup_console(False)
    print(f"=== {time.strftime('%Y-%m-%d %H:%M:%S')} {stage.describe()} (pid {os.getpid()})", flush=True)
    start = time.perf_counter()
    try:
        if cfg.storage is not None:
            fetch_inputs(cfg, stage)
        info = run_stage(on_node(cfg, assigned_gpus()), stage)
    except Interrupted as stop:
        print(f"=== stopped: {stop}", flush=True)
        return StageReport(stop.exit_code)
    except BaseException:
        traceback.print_exc()
        sys.stderr.flush()
        return StageReport(FAILED_EXIT_CODE)
    print(f"=== finished in {time.perf_counter() - start:.0f} s", flush=True)
    return StageReport(
        0, {**info, "wall_s": time.perf_counter() - start, "commit": commit(), "machine": machine()}
    )


def stage_resources(cfg: StudyConfig, stage: Stage) -> Resources:
    """CPUs for the stage's torch threads, its evaluation workers or its recording workers (whichever
    is most: they run one after the other), and ``--ray.train_gpus`` GPUs, else one when the policy it
    trains sits on a CUDA device."""
    base = cfg.base
    policy = cfg.iql_policy if stage.params.get("method") == Method.IQL else base.policy
    device = str(policy.device or "cpu")
    gpus = cfg.ray.train_gpus or (1 if device.startswith("cuda") else 0)
    cpus = max(base.torch_threads, base.eval.n_workers, base.deployment.workers)
    return Resources(cpus=cpus, gpus=gpus)


def on_node(cfg: StudyConfig, gpu_ids: list) -> StudyConfig:
    """The study config as a stage runs it on its node: on CUDA when Ray gave the task a GPU (Ray
    sets ``CUDA_VISIBLE_DEVICES`` to it), since the driver may have resolved the device to CPU."""
    if not gpu_ids:
        return cfg
    cfg = copy.deepcopy(cfg)
    for policy in (cfg.base.policy, cfg.iql_policy):
        policy.device = "cuda"
    return cfg


def moved(info: dict, recorded: str, cfg: StudyConfig) -> dict:
    """A marker's paths under the node's working copy ``recorded``, as they are in the output folder."""
    return json.loads(json.dumps(info).replace(recorded, str(cfg.output_dir)))


class StageLauncher:
    """Stages as calls on ``executor``, ``capacity`` at a time (None: as many as its resources hold)."""

    def __init__(self, cfg: StudyConfig, executor: Executor, capacity: int | None):
        self.cfg = cfg
        self.executor = executor
        self.capacity = capacity
        self.running: dict[Handle, Stage] = {}
        self.storage = None if cfg.storage is None else StageStorage(cfg.storage, cfg.output_dir)

    def start(self, stage: Stage) -> None:
        if self.storage is not None:
            put_inputs(self.storage, stage, stages_by_name(self.cfg))
        resources = stage_resources(self.cfg, stage)
        self.running[self.executor.submit(run_logged, (self.cfg, stage), resources, stage.name)] = stage

    def wait(self) -> list[tuple[Stage, int]]:
        """The stages that ended, with their exit codes, a finished one's marker written here; a lost
        stage's reason goes into its log."""
        ended = []
        for handle, outcome in self.executor.wait(list(self.running)):
            stage = self.running.pop(handle)
            manifest = None if self.storage is None else self.storage.fetch(stage)
            if outcome.exit is not Exit.FINISHED:
                with StudyLayout(self.cfg.output_dir).log(stage.name).open("a") as log:
                    log.write(f"=== {outcome.exit}: {outcome.error or outcome.signal}\n")
                ended.append((stage, outcome.exit_code()))
                continue
            report: StageReport = outcome.value
            if report.info is not None:
                info = report.info if manifest is None else moved(report.info, manifest["root"], self.cfg)
                RunLayout(self.cfg.output_dir).finish(stage.name, info, [])
            ended.append((stage, report.code))
        return ended

    def stop(self) -> None:
        self.executor.stop(list(self.running))
        self.running.clear()
