"""The Ray launcher (``--launcher=ray``): each stage a Ray task with the resources its config asks for.

A task runs the stage exactly as a local worker process does (``local_launcher.run_logged``: its log, its
marker once it has finished), in a Ray worker process of its own that exits afterwards, so no stage
inherits another's torch or simulator state. The stages meet through the output folder, which every
node must see at the same path (a shared file system, docs/study.md, "On a cluster"). Ray places the
tasks on the nodes that have the CPUs (and GPU) they ask for; ``--jobs`` does not cap them.
"""

from __future__ import annotations

import copy
from types import ModuleType

from lerobot_sirius.ray_session import wait_any
from lerobot_sirius.rounds.config import Method
from lerobot_sirius.study.config import StudyConfig
from lerobot_sirius.study.local_launcher import run_logged
from lerobot_sirius.study.plan import Stage

# Exit code of a task whose worker process died (killed, out of memory) before it returned one.
LOST_WORKER_EXIT_CODE = 1


def stage_resources(cfg: StudyConfig, stage: Stage) -> dict[str, float]:
    """CPUs for the stage's torch threads, its evaluation workers or its recording workers (whichever
    is most: they run one after the other), and ``--ray.train_gpus`` GPUs, else one when the policy it
    trains sits on a CUDA device."""
    base = cfg.base
    policy = cfg.iql_policy if stage.params.get("method") == Method.IQL else base.policy
    device = str(policy.device or "cpu")
    gpus = cfg.ray.train_gpus or (1 if device.startswith("cuda") else 0)
    cpus = max(base.torch_threads, base.eval.n_workers, base.deployment.workers)
    return {"num_cpus": cpus, "num_gpus": gpus}


def on_node(cfg: StudyConfig, gpu_ids: list) -> StudyConfig:
    """The study config as a stage runs it on its node: on CUDA when Ray gave the task a GPU (Ray
    sets ``CUDA_VISIBLE_DEVICES`` to it), since the driver may have resolved the device to CPU."""
    if not gpu_ids:
        return cfg
    cfg = copy.deepcopy(cfg)
    for policy in (cfg.base.policy, cfg.iql_policy):
        policy.device = "cuda"
    return cfg


def run_on_node(cfg: StudyConfig, stage: Stage) -> int:
    """A Ray task: the stage as a local worker runs it, on the GPU Ray gave it if any."""
    import ray

    return run_logged(on_node(cfg, ray.get_gpu_ids()), stage)


class RayLauncher:
    """Stages as Ray tasks, as many at once as the cluster's resources hold."""

    capacity = None

    def __init__(self, cfg: StudyConfig, ray: ModuleType):
        self.cfg = cfg
        self.ray = ray
        self.task = ray.remote(max_calls=1)(run_on_node)
        self.running: dict = {}

    def start(self, stage: Stage) -> None:
        options = {**stage_resources(self.cfg, stage), "name": stage.name}
        self.running[self.task.options(**options).remote(self.cfg, stage)] = stage

    def wait(self) -> list[tuple[Stage, int]]:
        ended = []
        for ref in wait_any(self.ray, list(self.running)):
            stage = self.running.pop(ref)
            try:
                ended.append((stage, self.ray.get(ref)))
            except self.ray.exceptions.RayError:
                ended.append((stage, LOST_WORKER_EXIT_CODE))
        return ended

    def stop(self) -> None:
        for ref in self.running:
            self.ray.cancel(ref, force=True)
        self.running.clear()
