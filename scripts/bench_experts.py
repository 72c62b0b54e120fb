"""Success rate of the scripted experts (and of the simulated operator with a zero-action robot).

Each expert runs 50 seeded episodes through ``lerobot-sirius eval --policy.type=expert`` (the same
command that evaluates trained policies). Then the simulated operator is put in the loop with a robot
policy that outputs zeros, and its team success rate, takeovers and intervention share are counted.

    python scripts/bench_experts.py --json outputs/bench_experts.json
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np
from tqdm import tqdm

from lerobot_sirius.cli import main as cli_main
from lerobot_sirius.envs.robosuite_env import RobosuiteEnv
from lerobot_sirius.evaluation import wilson_interval
from lerobot_sirius.formatting import format_table
from lerobot_sirius.teleop.simulated import SimulatedOperator, SimulatedOperatorConfig

TASKS = ("Lift", "NutAssemblySquare")


def expert_eval(task: str, episodes: int, workers: int, out: Path) -> dict:
    argv = [
        "eval",
        "--policy.type=expert",
        f"--env.task={task}",
        f"--eval.n_episodes={episodes}",
        f"--eval.n_workers={workers}",
        "--eval.seed=0",
        f"--output={out}",
        "--json",
    ]
    cli_main(argv)
    return json.loads(out.read_text())


def zero_policy_team(task: str, episodes: int) -> dict:
    """Team (zero-action robot + simulated operator) success, takeovers, share of operator frames."""
    env = RobosuiteEnv(task=task)
    op = SimulatedOperator(SimulatedOperatorConfig(task=task))
    op.attach(env)
    successes, takeovers, operator_frames, frames = 0, 0, 0, 0
    for seed in tqdm(range(episodes), desc=f"{task} team"):
        obs, _ = env.reset(seed=seed)
        op.reset_episode(seed)
        while True:
            command = op.gate(obs, np.zeros(7, dtype=np.float32))
            obs, _, terminated, truncated, info = env.step(command.action if command.active else np.zeros(7))
            frames += 1
            operator_frames += command.active
            if terminated or truncated:
                break
        successes += info["is_success"]
        takeovers += len(op.watch.takeovers)
    low, high = wilson_interval(successes, episodes)
    return {
        "task": task,
        "episodes": episodes,
        "team_success_rate": successes / episodes,
        "team_success_ci95": [low, high],
        "takeovers_per_episode": takeovers / episodes,
        "operator_frame_share": operator_frames / frames,
        "mean_episode_length": frames / episodes,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", type=Path, default=Path("outputs/bench_experts.json"))
    args = parser.parse_args()
    args.json.parent.mkdir(parents=True, exist_ok=True)
    experts = [
        expert_eval(task, args.episodes, args.workers, args.json.with_suffix(f".{task}.json"))
        for task in TASKS
    ]
    teams = [zero_policy_team(task, args.episodes) for task in TASKS]
    print(
        format_table(
            ["task", "episodes", "success", "95 % CI", "mean length", "episodes/min"],
            [
                [
                    r["task"],
                    r["n_episodes"],
                    r["success_rate"],
                    f"{r['success_ci95'][0]:.3f}-{r['success_ci95'][1]:.3f}",
                    r["mean_episode_length"],
                    r["episodes_per_minute"],
                ]
                for r in experts
            ],
        )
    )
    print()
    print(
        format_table(
            ["task", "episodes", "team success", "95 % CI", "takeovers/ep", "operator share", "mean length"],
            [
                [
                    t["task"],
                    t["episodes"],
                    t["team_success_rate"],
                    f"{t['team_success_ci95'][0]:.3f}-{t['team_success_ci95'][1]:.3f}",
                    t["takeovers_per_episode"],
                    t["operator_frame_share"],
                    t["mean_episode_length"],
                ]
                for t in teams
            ],
        )
    )
    summary = {
        "experts": [
            {k: v for k, v in r.items() if k != "episodes"}
            | {"failed_seeds": [e["seed"] for e in r["episodes"] if not e["success"]]}
            for r in experts
        ],
        "zero_policy_team": teams,
    }
    args.json.write_text(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
