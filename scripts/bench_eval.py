"""Evaluation speed against its floor: robosuite's own step plus the policy's own inference.

Both are measured in one process, on the same seeded NutAssemblySquare episodes (low-dim), one after
the other:

- ``eval``: the per-episode loop ``lerobot-sirius eval`` runs in each worker (``evaluation.run_episode``
  on the worker's ``RobosuiteEnv`` and policy actor), in ms per control step;
- ``floor``: the same episodes driven by hand, timing only the raw robosuite ``step`` (controller and
  physics) and only the policy's ``select_action`` on an already preprocessed batch.

The ratio eval / floor is what the study's evaluation time costs beyond simulation and inference
(observation conversion, processors, gym bookkeeping). The load average is printed with it, since
other work on the machine slows both sides unevenly.

    PI_1=outputs/study/study_cpu/runs/warm_start_seed_0/policies/policy_001/checkpoints/last/pretrained_model
    python scripts/bench_eval.py $PI_1 --episodes 5 --json outputs/bench_eval.json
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

from lerobot_sirius.compat import prepare_observation_for_inference
from lerobot_sirius.envs.configuration_robosuite import RobosuiteEnvConfig
from lerobot_sirius.envs.robosuite_env import RobosuiteEnv, lerobot_observation
from lerobot_sirius.evaluation import EvalPolicyArgs, local_worker
from lerobot_sirius.formatting import format_table
from lerobot_sirius.policy_loading import LoadedPolicy


def eval_loop(path: Path, task: str, horizon: int, seeds: list[int]) -> dict:
    """ms per step of the evaluation's own episode loop, in this process."""
    env = RobosuiteEnvConfig(task=task, episode_length=horizon)
    with local_worker(env, EvalPolicyArgs(path=path, device="cpu")) as episode:
        start, steps = time.perf_counter(), 0
        for seed in seeds:
            steps += episode(seed).length
        return {"steps": steps, "ms_per_step": 1000 * (time.perf_counter() - start) / steps}


def floor_loop(path: Path, task: str, horizon: int, seeds: list[int]) -> dict:
    """The same episodes, timing robosuite's step and the policy's select_action alone."""
    policy = LoadedPolicy(path)
    env = RobosuiteEnv(task=task, horizon=horizon)
    sim_s, policy_s, steps = 0.0, 0.0, 0
    for seed in seeds:
        observation, _ = env.reset(seed=seed)
        policy.reset(seed)
        for _ in range(horizon):
            wanted = {
                k: v for k, v in lerobot_observation(observation).items() if k in policy.config.input_features
            }
            with torch.inference_mode():
                batch = policy.preprocessor(
                    prepare_observation_for_inference(wanted, policy.device, env.task_description)
                )
                t0 = time.perf_counter()
                raw = policy.policy.select_action(batch)
                policy_s += time.perf_counter() - t0
                action = policy.postprocessor(raw).squeeze(0).numpy()
            action = np.clip(action.astype(np.float64), -1.0, 1.0)
            t0 = time.perf_counter()
            env.raw_obs, _, _, _ = env.sim_env.step(action)
            sim_s += time.perf_counter() - t0
            steps += 1
            observation = env._observation()
            if env.is_success():
                break
    env.close()
    return {"steps": steps, "robosuite_ms": 1000 * sim_s / steps, "select_action_ms": 1000 * policy_s / steps}


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("policy", type=Path, help="a pretrained_model folder (low-dim)")
    parser.add_argument("--task", default="NutAssemblySquare")
    parser.add_argument("--horizon", type=int, default=400)
    parser.add_argument("--episodes", type=int, default=5)
    parser.add_argument("--seed", type=int, default=100_000)
    parser.add_argument("--json", type=Path, help="also write the results here")
    args = parser.parse_args()
    torch.set_num_threads(1)
    seeds = [args.seed + i for i in range(args.episodes)]
    load_before = os.getloadavg()[0]
    ev = eval_loop(args.policy, args.task, args.horizon, seeds)
    floor = floor_loop(args.policy, args.task, args.horizon, seeds)
    floor_ms = floor["robosuite_ms"] + floor["select_action_ms"]
    result = {
        "policy": str(args.policy),
        "task": args.task,
        "seeds": seeds,
        "eval": ev,
        "floor": floor,
        "floor_ms_per_step": floor_ms,
        "ratio": ev["ms_per_step"] / floor_ms,
        "load_average": [load_before, os.getloadavg()[0]],
        "cores": len(os.sched_getaffinity(0)),
    }
    rows = [
        ["eval (run_episode)", ev["steps"], ev["ms_per_step"]],
        ["robosuite step", floor["steps"], floor["robosuite_ms"]],
        ["select_action", floor["steps"], floor["select_action_ms"]],
        ["floor (sum)", floor["steps"], floor_ms],
    ]
    print(format_table(["part", "steps", "ms/step"], rows, digits=2))
    load = result["load_average"]
    print(f"\nratio eval / floor: {result['ratio']:.2f} (load average {load[0]:.1f} -> {load[1]:.1f})")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
