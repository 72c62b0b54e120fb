"""Benchmark the robosuite environment wrapper and parallel evaluation.

1. Steps per second of raw robosuite (``robosuite.make`` with the same settings) against
   ``RobosuiteEnv`` on the same actions, low-dim and with two 84x84 cameras (OSMesa). The two are
   timed in alternating blocks and the medians compared, so that load from other processes on the
   machine hits both alike.
2. Evaluation throughput: scripted-expert episodes per minute through ``lerobot-sirius eval``'s
   Python entry point with 1 and 2 worker processes (worker start-up included).

    python scripts/bench_env.py --json outputs/bench_env.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
from tqdm import tqdm

from lerobot_sirius.envs.robosuite_env import (
    CAMERAS,
    DEFAULT_CONTROL_FREQ,
    RobosuiteEnv,
    make_robosuite_env,
    seeded_global_rngs,
)
from lerobot_sirius.evaluation import evaluate
from lerobot_sirius.formatting import format_table


def block_rate(step, actions: np.ndarray) -> float:
    start = time.perf_counter()
    for action in actions:
        step(action)
    return len(actions) / (time.perf_counter() - start)


def compare_steps(task: str, cameras: tuple[str, ...], blocks: int, block_steps: int, size: int) -> dict:
    """Median steps/s of raw robosuite and of RobosuiteEnv over alternating blocks of random actions."""
    with seeded_global_rngs(0):
        raw = make_robosuite_env(task, 10**6, cameras, size, DEFAULT_CONTROL_FREQ, offscreen=False)
    ours = RobosuiteEnv(task=task, horizon=10**6, cameras=cameras, image_size=size)
    raw.reset()
    ours.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-0.3, 0.3, (block_steps, 7))
    rates: dict[str, list[float]] = {"raw": [], "ours": []}
    for _ in tqdm(range(blocks), desc=f"{task} cameras={len(cameras)}"):
        rates["raw"].append(block_rate(raw.step, actions))
        rates["ours"].append(block_rate(ours.step, actions))
    raw_sps, ours_sps = statistics.median(rates["raw"]), statistics.median(rates["ours"])
    raw.close()
    ours.close()
    return {
        "task": task,
        "cameras": len(cameras),
        "steps": blocks * block_steps,
        "raw_steps_per_s": raw_sps,
        "env_steps_per_s": ours_sps,
        "overhead": raw_sps / ours_sps - 1.0,
    }


def eval_throughput(task: str, episodes: int, workers: int) -> dict:
    result = evaluate(task, n_episodes=episodes, n_workers=workers, seed=0, progress=True)
    return {
        "task": task,
        "workers": workers,
        "episodes": episodes,
        "success_rate": result["success_rate"],
        "mean_episode_length": result["mean_episode_length"],
        "wall_s": result["wall_s"],
        "episodes_per_minute": result["episodes_per_minute"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="NutAssemblySquare")
    parser.add_argument("--blocks", type=int, default=5)
    parser.add_argument("--low-dim-steps", type=int, default=200, help="steps per block, low-dim")
    parser.add_argument("--camera-steps", type=int, default=20, help="steps per block, two cameras")
    parser.add_argument("--image-size", type=int, default=84)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()

    steps = [
        compare_steps(args.task, (), args.blocks, args.low_dim_steps, args.image_size),
        compare_steps(args.task, CAMERAS, args.blocks, args.camera_steps, args.image_size),
    ]
    evals = [eval_throughput(args.task, args.eval_episodes, workers) for workers in (1, 2)]
    print(
        format_table(
            ["task", "cameras", "steps", "raw steps/s", "env steps/s", "overhead"],
            [
                [
                    s["task"],
                    s["cameras"],
                    s["steps"],
                    s["raw_steps_per_s"],
                    s["env_steps_per_s"],
                    f"{100 * s['overhead']:+.1f} %",
                ]
                for s in steps
            ],
            digits=1,
        )
    )
    print()
    print(
        format_table(
            ["task", "workers", "episodes", "success", "mean length", "wall (s)", "episodes/min"],
            [
                [
                    e["task"],
                    e["workers"],
                    e["episodes"],
                    e["success_rate"],
                    e["mean_episode_length"],
                    e["wall_s"],
                    e["episodes_per_minute"],
                ]
                for e in evals
            ],
            digits=2,
        )
    )
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"steps": steps, "eval": evals}, indent=2))


if __name__ == "__main__":
    main()
