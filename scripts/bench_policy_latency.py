"""Inference latency per control step of saved policies, as the record loop calls them.

Each policy proposes one action per step of seeded NutAssemblySquare episodes (low-dim) through
``LoadedPolicy.propose``, the call ``record`` and ``eval`` make; the policy's own actions are executed,
so its state (an LSTM, an action queue) evolves as in an autonomous episode. An action-chunking policy
plans on some steps and pops its queue on the others, so its mean and its 90th percentile differ.

    RUNS=outputs/rounds; LAST=policies/policy_001/checkpoints/last/pretrained_model
    python scripts/bench_policy_latency.py $RUNS/quickstart/$LAST $RUNS/quickstart_act/$LAST \\
        --json outputs/latency.json
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

import numpy as np
import torch

from lerobot_sirius.envs.robosuite_env import RobosuiteEnv, lerobot_observation
from lerobot_sirius.formatting import format_table
from lerobot_sirius.policy_loading import LoadedPolicy


def measure(path: Path, task: str, episodes: int, steps: int, seed: int) -> dict:
    """Milliseconds per ``propose`` call over ``episodes`` episodes of ``steps`` steps."""
    policy = LoadedPolicy(path)
    env = RobosuiteEnv(task=task, terminate_on_success=False)
    times = []
    for episode in range(episodes):
        observation, _ = env.reset(seed=seed + episode)
        policy.reset(seed + episode)
        for _ in range(steps):
            start = time.perf_counter()
            action = policy.propose(lerobot_observation(observation), env.task_description)
            times.append(1000 * (time.perf_counter() - start))
            observation, *_ = env.step(action)
    ms = np.array(times)
    return {
        "policy": str(path),
        "type": policy.config.type,
        "steps": int(ms.size),
        "mean_ms": float(ms.mean()),
        "median_ms": float(np.median(ms)),
        "p90_ms": float(np.percentile(ms, 90)),
        "max_ms": float(ms.max()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policies", type=Path, nargs="+", help="pretrained_model folders")
    parser.add_argument("--task", default="NutAssemblySquare")
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--seed", type=int, default=5000)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(int(os.environ["OMP_NUM_THREADS"]))
    rows = [measure(path, args.task, args.episodes, args.steps, args.seed) for path in args.policies]
    print(format_table(
        ["type", "steps", "mean ms", "median ms", "p90 ms", "max ms", "policy"],
        [[r["type"], r["steps"], r["mean_ms"], r["median_ms"], r["p90_ms"], r["max_ms"], r["policy"]]
         for r in rows],
    ))  # fmt: skip
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"task": args.task, "results": rows}, indent=2))


if __name__ == "__main__":
    main()
