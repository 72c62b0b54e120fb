"""Evaluation throughput on Ray workers against the local process pool, on the same seeded trials.

Runs ``lerobot-sirius eval``'s own ``run_eval`` twice with the same settings, once on the local pool
(``--eval.n_workers``) and once on as many Ray actors of a Ray instance started for it
(``--eval.backend=ray``), alternating ``--repeats`` times; each wall time includes starting the
workers (and, for Ray, the instance); every worker runs one OpenMP thread. Prints episodes per
minute and whether the per-episode outcomes (seed, success, length) are identical.

    python scripts/bench_eval_backends.py --task NutAssemblySquare --episodes 20 --workers 2 \\
        --json outputs/bench_eval_backends.json
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
# One thread per worker on both sides (Ray gives its one-CPU actors one OpenMP thread by itself).
os.environ.setdefault("OMP_NUM_THREADS", "1")

from lerobot_sirius.envs.configuration_robosuite import RobosuiteEnvConfig
from lerobot_sirius.evaluation import (
    EXPERT,
    Backend,
    EvalCommandConfig,
    EvalPolicyArgs,
    EvalSettings,
    run_eval,
)
from lerobot_sirius.formatting import format_table
from lerobot_sirius.ray_session import RayConfig


def config(args: argparse.Namespace, backend: Backend) -> EvalCommandConfig:
    policy = EvalPolicyArgs(type=EXPERT) if args.policy is None else EvalPolicyArgs(path=args.policy)
    return EvalCommandConfig(
        env=RobosuiteEnvConfig(task=args.task),
        policy=policy,
        eval=EvalSettings(
            n_episodes=args.episodes, n_workers=args.workers, seed=args.seed, backend=backend.value
        ),
        ray=RayConfig(num_cpus=args.workers),
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--task", default="NutAssemblySquare")
    parser.add_argument(
        "--policy", type=Path, help="a pretrained_model folder (default: the scripted expert)"
    )
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--json", type=Path, help="also write the results here")
    args = parser.parse_args()
    runs: dict[str, list[dict]] = {b.value: [] for b in Backend}
    load_before = os.getloadavg()[0]
    for _ in range(args.repeats):
        for backend in Backend:
            runs[backend.value].append(run_eval(config(args, backend), progress=False))
    per_minute = {b: [r["episodes_per_minute"] for r in results] for b, results in runs.items()}
    best = {b: max(values) for b, values in per_minute.items()}
    identical = all(r["episodes"] == runs[Backend.LOCAL][0]["episodes"] for rs in runs.values() for r in rs)
    result = {
        "task": args.task,
        "policy": str(args.policy or EXPERT),
        "episodes": args.episodes,
        "workers": args.workers,
        "seed": args.seed,
        "wall_s": {b: [r["wall_s"] for r in results] for b, results in runs.items()},
        "episodes_per_minute": per_minute,
        "local_over_ray": best[Backend.LOCAL] / best[Backend.RAY],
        "identical_episodes": identical,
        "success_rate": runs[Backend.LOCAL][0]["success_rate"],
        "load_average": [load_before, os.getloadavg()[0]],
        "cores": len(os.sched_getaffinity(0)),
    }
    rows = [[b, min(result["wall_s"][b]), best[b]] for b in per_minute]
    print(format_table(["backend", "wall s (best)", "episodes/min (best)"], rows, digits=2))
    load = result["load_average"]
    print(
        f"\nlocal / ray throughput: {result['local_over_ray']:.2f}; identical episodes: {identical} "
        f"(load average {load[0]:.1f} -> {load[1]:.1f})"
    )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
