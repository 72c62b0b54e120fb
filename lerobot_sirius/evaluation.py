"""Autonomous success of a policy (or of the scripted expert) in simulation, with a 95 % interval.

Episodes run in actors of an executor (``lerobot_sirius.executor``: worker processes here, or with
``--eval.backend=ray`` Ray actors spread over a cluster; with one local worker, in this process), each
building its environment and actor once. An actor lost mid-episode (killed, out of memory, its node
gone) is replaced and its episode run again on the same seed. Episode ``i`` uses
seed ``seed + i`` for the environment reset, the policy's sampling and the expert's style, so the
result does not depend on the number of workers nor on where they run. LeRobot's own
``lerobot-eval`` batches environments in one process and reports no interval, hence this module; the
policy itself is loaded by :mod:`lerobot_sirius.policy_loading`, with LeRobot's factories.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field, replace
from enum import StrEnum
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from tqdm import tqdm

from lerobot_sirius.envs.configuration_robosuite import RobosuiteEnvConfig, SimEnvConfig
from lerobot_sirius.errors import SiriusDataError, check_choice
from lerobot_sirius.executor import Executor, Exit, Resources
from lerobot_sirius.executor.local import LocalExecutor
from lerobot_sirius.executor.ray_engine import RayExecutor
from lerobot_sirius.experts.style import ExpertStyleConfig
from lerobot_sirius.policy_files import PolicyFiles, pack_policy
from lerobot_sirius.policy_loading import check_policy_path
from lerobot_sirius.ray_session import RayConfig, ray_session
from lerobot_sirius.references import PolicyRef
from lerobot_sirius.stopping import Interrupted

EXPERT = "expert"
# ``--policy.type=robomimic --policy.path=MODEL.pth``: a robomimic checkpoint (``robomimic_peer``).
ROBOMIMIC = "robomimic"
Z_95 = 1.959964  # two-sided 95 % normal quantile, for the Wilson interval


@dataclass
class EvalPolicyArgs(PolicyRef):
    """Which actor to evaluate: ``--policy.type=expert``, ``--policy.path=DIR`` (a LeRobot checkpoint), or
    ``--policy.type=robomimic --policy.path=MODEL.pth`` (a robomimic checkpoint)."""

    type: str | None = None
    # The expert's per-episode style ranges (``--policy.style.action_noise='[0.3,0.3]'`` makes it weaker).
    style: ExpertStyleConfig = field(default_factory=ExpertStyleConfig)


class Backend(StrEnum):
    """Where the workers run: processes on this machine, or Ray actors (``--ray.address``)."""

    LOCAL = "local"
    RAY = "ray"


@dataclass
class EvalSettings:
    n_episodes: int = 50
    n_workers: int = 1
    seed: int = 0
    backend: str = Backend.LOCAL.value
    # Times one episode is run again when the worker running it is lost (killed, its node gone).
    lost_worker_retries: int = 1

    def __post_init__(self) -> None:
        check_choice(self.backend, list(Backend), "--eval.backend")
        if self.lost_worker_retries < 0:
            raise SiriusDataError(f"--eval.lost_worker_retries={self.lost_worker_retries} must be >= 0")


@dataclass
class EvalCommandConfig:
    # ``--env.type=robosuite`` (the default, and the only simulated env with experts and an operator).
    env: SimEnvConfig = field(default_factory=RobosuiteEnvConfig)
    policy: EvalPolicyArgs = field(default_factory=EvalPolicyArgs)
    eval: EvalSettings = field(default_factory=EvalSettings)
    # The Ray cluster of ``--eval.backend=ray`` (none: an instance started here and stopped after).
    ray: RayConfig = field(default_factory=RayConfig)
    json: bool = False  # print the result as JSON instead of a table
    output: Path | None = None  # also write the JSON result to this file


@dataclass
class EpisodeResult:
    seed: int
    success: bool
    length: int


class Actor(Protocol):
    """Something that acts in a ``RobosuiteEnv``: the scripted expert or a pretrained policy."""

    def reset(self, seed: int) -> None: ...

    def act(self, env: Any, observation: dict) -> np.ndarray: ...


class ExpertActor:
    """The task's scripted expert, its style drawn from each episode's seed."""

    def __init__(self, task: str, style: ExpertStyleConfig):
        from lerobot_sirius.experts import make_expert

        self.expert = make_expert(task)
        self.expert.config.style = style

    def reset(self, seed: int) -> None:
        self.expert.reset(seed)

    def act(self, env: Any, observation: dict) -> np.ndarray:
        return self.expert.act(env)


class PolicyActor:
    """A saved policy acting on the environment's observations."""

    def __init__(self, path: Path, device: str):
        import torch

        from lerobot_sirius.policy_loading import LoadedPolicy

        torch.set_num_threads(1)
        self.loaded = LoadedPolicy(path, device)

    def reset(self, seed: int) -> None:
        self.loaded.reset(seed)

    def act(self, env: Any, observation: dict) -> np.ndarray:
        from lerobot_sirius.envs.robosuite_env import lerobot_observation

        return self.loaded.propose(lerobot_observation(observation), env.task_description)


def check_policy(policy: EvalPolicyArgs) -> None:
    """One of ``--policy.type=expert``, ``--policy.path=DIR`` (an existing directory) or a robomimic
    checkpoint file is required."""
    if policy.type == ROBOMIMIC:
        if policy.path is None or not Path(policy.path).is_file():
            raise SiriusDataError(
                f"--policy.type=robomimic needs --policy.path=MODEL.pth, a robomimic checkpoint file "
                f"(got {policy.path})"
            )
        return
    if policy.path is None and policy.type != EXPERT:
        raise SiriusDataError("eval needs --policy.path=DIR (a pretrained policy) or --policy.type=expert")
    if policy.path is not None:
        check_policy_path(policy.path)


def make_actor(task: str, policy: EvalPolicyArgs) -> Actor:
    if policy.type == ROBOMIMIC:
        from lerobot_sirius.robomimic_peer import RobomimicActor

        return RobomimicActor(Path(policy.path), policy.device)
    if policy.path is None:
        return ExpertActor(task, policy.style)
    return PolicyActor(Path(policy.path), policy.device)


_WORKER: dict[str, Any] = {}


def _init_worker(env_cfg: RobosuiteEnvConfig, policy: EvalPolicyArgs) -> None:
    """Build this worker's environment and actor once."""
    from lerobot_sirius.envs.robosuite_env import RobosuiteEnv

    _WORKER["env"] = RobosuiteEnv(task=env_cfg.task, **{**env_cfg.gym_kwargs, "render_mode": None})
    _WORKER["actor"] = make_actor(env_cfg.task, policy)


@contextlib.contextmanager
def local_worker(
    env_cfg: RobosuiteEnvConfig, policy: EvalPolicyArgs
) -> Iterator[Callable[[int], EpisodeResult]]:
    """This process as an evaluation worker: environment and actor built once and closed at the end;
    yields :func:`run_episode` (one worker needs no pool, and benchmarks time the same loop)."""
    _init_worker(env_cfg, policy)
    try:
        yield run_episode
    finally:
        _WORKER.pop("env").close()
        _WORKER.clear()


def run_episode(seed: int) -> EpisodeResult:
    """One episode in this worker's environment, until success or the horizon."""
    env, actor = _WORKER["env"], _WORKER["actor"]
    observation, info = env.reset(seed=seed)
    actor.reset(seed)
    length = 0
    while True:
        observation, _, terminated, truncated, info = env.step(actor.act(env, observation))
        length += 1
        if terminated or truncated:
            return EpisodeResult(seed=seed, success=bool(info["is_success"]), length=length)


class EpisodeWorker:
    """An executor actor holding one evaluation worker (its own process, environment and actor); with
    ``shipped``, the policy's files come with it instead of being read at ``policy.path``."""

    def __init__(
        self, env_cfg: RobosuiteEnvConfig, policy: EvalPolicyArgs, shipped: PolicyFiles | None = None
    ):
        if shipped is not None:
            policy = replace(policy, path=shipped.unpack())
        _init_worker(env_cfg, policy)

    def run(self, seed: int) -> EpisodeResult:
        return run_episode(seed)


def actor_resources(policy: EvalPolicyArgs) -> Resources:
    """One CPU per evaluation actor, and a GPU when its policy runs on CUDA."""
    return Resources(cpus=1, gpus=1 if str(policy.device).startswith("cuda") else 0)


def executor_episodes(
    executor: Executor,
    cfg: EvalCommandConfig,
    seeds: list[int],
    workers: int,
    bar: tqdm,
    shipped: Any = None,
) -> tuple[list[EpisodeResult], int]:
    """The episodes of ``seeds`` on ``workers`` actors of ``executor``, each handed the next seed as soon
    as it is free, and how many were run again because their worker was lost. An actor lost mid-episode is
    replaced and its seed run again, up to ``--eval.lost_worker_retries`` times per seed; a failed episode
    or a stopped actor stops them all. ``shipped`` (the policy's files, or Ray's reference to them) goes to
    every actor."""

    def start() -> Any:
        args = (cfg.env, cfg.policy, shipped)
        return executor.actor(EpisodeWorker, args, actor_resources(cfg.policy), "eval worker")

    queue, idle, running = list(seeds), [start() for _ in range(workers)], {}
    results, lost = [], Counter()
    try:
        while queue or running:
            while idle and queue:
                actor, seed = idle.pop(), queue.pop(0)
                running[executor.call(actor, "run", seed)] = (actor, seed)
            for handle, outcome in executor.wait(list(running)):
                actor, seed = running.pop(handle)
                if outcome.exit is Exit.FINISHED:
                    results.append(outcome.value)
                    idle.append(actor)
                    bar.update(1)
                elif outcome.exit is Exit.LOST and lost[seed] < cfg.eval.lost_worker_retries:
                    lost[seed] += 1
                    executor.stop([actor])
                    queue.insert(0, seed)
                    idle.append(start())
                elif outcome.exit is Exit.STOPPED:
                    raise Interrupted(outcome.signal or "SIGTERM", f"evaluation episode {seed}")
                else:
                    raise outcome.exception or SiriusDataError(f"evaluation episode {seed}: {outcome.error}")
    finally:
        executor.stop(idle + [actor for actor, _ in running.values()])
    return results, sum(lost.values())


def wilson_interval(successes: int, n: int) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate (sensible at 0 % and 100 %, unlike the normal one)."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    centre = (p + Z_95**2 / (2 * n)) / (1 + Z_95**2 / n)
    half = Z_95 * math.sqrt(p * (1 - p) / n + Z_95**2 / (4 * n**2)) / (1 + Z_95**2 / n)
    low = 0.0 if successes == 0 else max(0.0, centre - half)  # exact bounds where rounding would miss
    high = 1.0 if successes == n else min(1.0, centre + half)
    return low, high


def summarise(results: list[EpisodeResult], cfg: EvalCommandConfig, wall_s: float, reruns: int = 0) -> dict:
    results = sorted(results, key=lambda r: r.seed)
    successes = sum(r.success for r in results)
    low, high = wilson_interval(successes, len(results))
    return {
        "task": cfg.env.task,
        "policy": EXPERT if cfg.policy.path is None else str(cfg.policy.path),
        "n_episodes": len(results),
        "n_workers": cfg.eval.n_workers,
        "backend": cfg.eval.backend,
        "seed": cfg.eval.seed,
        "horizon": cfg.env.episode_length,
        "success_rate": successes / max(1, len(results)),
        "success_ci95": [low, high],
        "mean_episode_length": float(np.mean([r.length for r in results])) if results else 0.0,
        "wall_s": wall_s,
        "episodes_per_minute": 60.0 * len(results) / wall_s if wall_s > 0 else 0.0,
        "reruns_after_lost_worker": reruns,
        "episodes": [asdict(r) for r in results],
    }


def run_eval(cfg: EvalCommandConfig, progress: bool = True) -> dict:
    """Evaluate ``cfg.policy`` on ``cfg.env`` over ``cfg.eval`` and return the summary dict."""
    check_policy(cfg.policy)
    if cfg.eval.n_episodes < 1 or cfg.eval.n_workers < 1:
        raise SiriusDataError("--eval.n_episodes and --eval.n_workers must be at least 1")
    seeds = [cfg.eval.seed + i for i in range(cfg.eval.n_episodes)]
    workers = min(cfg.eval.n_workers, len(seeds))
    start = time.perf_counter()
    bar = {"total": len(seeds), "desc": "eval episodes", "disable": not progress}
    if cfg.eval.backend == Backend.RAY:
        with ray_session(cfg.ray, "--eval.backend=ray") as ray, tqdm(**bar) as shown:
            workers = max(1, min(workers, int(ray.cluster_resources().get("CPU", 1))))  # every actor starts
            # Through the object store: an actor's node need not see --policy.path.
            shipped = None if cfg.policy.path is None else ray.put(pack_policy(Path(cfg.policy.path)))
            executor = RayExecutor(ray, cfg.ray)
            results, reruns = executor_episodes(executor, cfg, seeds, workers, shown, shipped)
    elif workers == 1:  # in this process: no worker start-up cost
        with local_worker(cfg.env, cfg.policy) as episode:
            results, reruns = list(tqdm(map(episode, seeds), **bar)), 0
    else:
        with tqdm(**bar) as shown:
            results, reruns = executor_episodes(LocalExecutor(), cfg, seeds, workers, shown)
    return summarise(results, cfg, time.perf_counter() - start, reruns)


def evaluate(
    task: str,
    policy_path: str | Path | None = None,
    n_episodes: int = 50,
    n_workers: int = 1,
    seed: int = 0,
    horizon: int | None = None,
    cameras: tuple[str, ...] = (),
    image_size: int = 84,
    device: str = "cpu",
    progress: bool = False,
    expert_style: ExpertStyleConfig | None = None,
) -> dict:
    """Python entry point of ``eval`` (used by ``rounds``); ``policy_path=None`` runs the scripted expert
    (with ``expert_style``'s ranges if given)."""
    env = RobosuiteEnvConfig(task=task, episode_length=horizon, cameras=list(cameras), image_size=image_size)
    cfg = EvalCommandConfig(
        env=env,
        policy=EvalPolicyArgs(
            type=EXPERT if policy_path is None else None,
            path=policy_path,
            device=device,
            style=expert_style or ExpertStyleConfig(),
        ),
        eval=EvalSettings(n_episodes=n_episodes, n_workers=n_workers, seed=seed),
    )
    return run_eval(cfg, progress=progress)
