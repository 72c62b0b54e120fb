"""Team (robot policy + simulated operator) success and operator workload over seeded episodes.

Each episode runs the way ``lerobot-sirius record --teleop.type=simulated --policy.path=...`` runs
it: the policy proposes an action every step (its recurrent state follows the whole episode), the
simulated operator gates it, and the episode ends once the task has stayed solved for
``--success-hold-frames`` steps (record's ``--episode.success_hold_frames``) or at the horizon.
Frames the operator drives are INTV, the others ROBOT. The policy is a saved checkpoint
(``--policy DIR``), a randomly initialised ``bc_rnn`` (``--policy random``) or a robot that outputs
zeros (``--policy zero``).

    python scripts/bench_operator.py --policy outputs/weak/pretrained_model --episodes 100 --seed 1000 \\
        --json outputs/bench_operator_weak.json
    python scripts/bench_operator.py --policy random --episodes 100 --seed 1000
    python scripts/bench_operator.py --policy zero --episodes 20 --operator reaction_frames=10

Printed: team success (95 % Wilson CI), interventions, their length (median, percentiles, max),
interventions still running on the horizon's last frame, the operator's share of frames, and the
operator's reasons for taking over. The JSON adds one row per episode with the operator's trace. The trace is
checked against the recorded classes (every INTV run is one takeover-to-hand-back interval).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

import numpy as np
import torch

from lerobot_sirius.envs.robosuite_env import (
    ACTION_DIM,
    ENV_STATE_DIMS,
    STATE_NAMES,
    TASK_HORIZONS,
    RobosuiteEnv,
    lerobot_observation,
)
from lerobot_sirius.evaluation import wilson_interval
from lerobot_sirius.formatting import format_table
from lerobot_sirius.policy_loading import LoadedPolicy
from lerobot_sirius.teleop.simulated import SimulatedOperator, SimulatedOperatorConfig

ZERO, RANDOM = "zero", "random"
PERCENTILES = (25, 75, 90)


class ZeroPolicy:
    """A robot that never moves (the operator must do everything)."""

    def reset(self, seed: int) -> None:
        """Nothing to reset."""

    def propose(self, observation: dict, task: str) -> np.ndarray:
        return np.zeros(ACTION_DIM, dtype=np.float32)


def save_random_policy(task: str, path: Path, seed: int) -> Path:
    """A randomly initialised low-dim ``bc_rnn`` (cpu preset), saved the LeRobot way."""
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_sirius.policies.bc_rnn.configuration_bc_rnn import BCRNNConfig
    from lerobot_sirius.policies.bc_rnn.modeling_bc_rnn import BCRNNPolicy

    torch.manual_seed(seed)
    n_state, n_env = len(STATE_NAMES), ENV_STATE_DIMS[task]
    config = BCRNNConfig(
        device="cpu",
        input_features={
            "observation.state": PolicyFeature(type=FeatureType.STATE, shape=(n_state,)),
            "observation.environment_state": PolicyFeature(type=FeatureType.ENV, shape=(n_env,)),
        },
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(ACTION_DIM,))},
    )
    stats = {
        "observation.state": {"mean": torch.zeros(n_state), "std": torch.ones(n_state)},
        "observation.environment_state": {"mean": torch.zeros(n_env), "std": torch.ones(n_env)},
        "action": {"min": -torch.ones(ACTION_DIM), "max": torch.ones(ACTION_DIM)},
    }
    pre, post = make_pre_post_processors(config, dataset_stats=stats)
    for part in (BCRNNPolicy(config), pre, post):
        part.save_pretrained(path)
    return path


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) of each run of True in a boolean frame mask."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist(), strict=True))


def run_episode(env: RobosuiteEnv, op: SimulatedOperator, policy, seed: int, hold: int) -> dict:
    """One gated episode; per-episode outcome, INTV runs and the operator's trace."""
    obs, _ = env.reset(seed=seed)
    op.reset_episode(seed)
    policy.reset(seed)
    intv, streak, success, end = [], 0, False, "horizon"
    for _ in range(env.horizon):
        proposal = policy.propose(lerobot_observation(obs), env.task_description)
        command = op.gate(obs, proposal)
        action = command.action if command.active else proposal
        intv.append(bool(command.active))
        obs, _, _, _, info = env.step(action)
        streak = streak + 1 if info["is_success"] else 0
        success |= bool(info["is_success"])
        if streak >= hold:
            end = "success"
            break
    mask = np.array(intv)
    trace = op.trace()
    intervals = runs(mask)
    traced = [(e.frame, e.end) for e in trace.interventions(len(mask))]
    if traced != intervals:
        raise AssertionError(f"seed {seed}: trace {traced} differs from the INTV runs {intervals}")
    return {
        "seed": seed,
        "success": end == "success" or success,
        "end": end,
        "frames": len(mask),
        "intv_frames": int(mask.sum()),
        "interventions": [[a, b] for a, b in intervals],
        # Still driving on the horizon's last frame (even if the success hold ended there too).
        "at_horizon": bool(len(mask) == env.horizon and mask[-1]),
        "trace": trace.to_dict(),
    }


def load_outcomes(path: Path) -> list[dict]:
    """Episodes from the ``--outcomes_log`` of ``lerobot-sirius record --teleop.type=simulated``."""
    episodes = []
    for line in path.read_text().splitlines():
        record = json.loads(line)
        trace = record["operator"]
        intervals = [(i["frame"], i["end"]) for i in trace["interventions"]]
        held_to_end = bool(intervals) and intervals[-1][1] == record["frames"]
        if sum(b - a for a, b in intervals) != record["intv_frames"]:
            raise AssertionError(f"seed {record['seed']}: the trace's interventions are not the INTV frames")
        episodes.append(
            {
                "seed": record["seed"],
                "success": bool(record["success"]),
                "end": record["reason"],
                "frames": record["frames"],
                "intv_frames": record["intv_frames"],
                "interventions": [[a, b] for a, b in intervals],
                "at_horizon": trace["horizon_holder"] == "operator" and held_to_end,
                "policy": record.get("policy"),
                "trace": trace,
            }
        )
    return episodes


def summarise(
    episodes: list[dict], args: argparse.Namespace, config: SimulatedOperatorConfig, wall_s: float
) -> dict:
    n = len(episodes)
    successes = sum(e["success"] for e in episodes)
    lengths = np.array([b - a for e in episodes for a, b in e["interventions"]])
    frames = sum(e["frames"] for e in episodes)
    reasons = Counter(i["reason"] for e in episodes for i in e["trace"]["interventions"])
    low, high = wilson_interval(successes, n)
    stat = (lambda f: float(f(lengths))) if lengths.size else (lambda f: None)
    return {
        "task": args.task,
        "policy": episodes[0].get("policy") or "?" if args.from_outcomes else args.policy,
        "episodes": n,
        "seeds": [e["seed"] for e in episodes],
        "horizon": episodes[0]["trace"]["horizon"] if episodes else None,
        "success_hold_frames": args.success_hold_frames,
        "team_success_rate": successes / max(n, 1),
        "team_success_ci95": [low, high],
        "failed_seeds": [e["seed"] for e in episodes if not e["success"]],
        "interventions": int(lengths.size),
        "interventions_per_episode": lengths.size / max(n, 1),
        "intervention_length_median": stat(np.median),
        **{f"intervention_length_p{p}": stat(lambda x, p=p: np.percentile(x, p)) for p in PERCENTILES},
        "intervention_length_max": stat(np.max),
        "interventions_at_horizon": sum(e["at_horizon"] for e in episodes),
        "operator_frame_share": sum(e["intv_frames"] for e in episodes) / max(frames, 1),
        "mean_episode_length": frames / max(n, 1),
        "takeover_reasons": dict(reasons.most_common()),
        "operator_config": dataclasses.asdict(config),
        "wall_s": wall_s,
        "per_episode": episodes,
    }


def print_table(s: dict) -> None:
    low, high = s["team_success_ci95"]
    pct = "/".join(f"{s[f'intervention_length_p{p}'] or 0:.0f}" for p in PERCENTILES)
    print(
        format_table(
            [
                "task",
                "policy",
                "episodes",
                "team success",
                "95 % CI",
                "interventions",
                "median len",
                "p25/p75/p90",
                "max len",
                "at horizon",
                "operator share",
                "mean length",
            ],
            [
                [
                    s["task"],
                    Path(s["policy"]).name if s["policy"] not in (ZERO, RANDOM) else s["policy"],
                    s["episodes"],
                    s["team_success_rate"],
                    f"{low:.3f}-{high:.3f}",
                    s["interventions"],
                    s["intervention_length_median"],
                    pct,
                    s["intervention_length_max"],
                    s["interventions_at_horizon"],
                    s["operator_frame_share"],
                    s["mean_episode_length"],
                ]
            ],
            digits=3,
        )
    )
    print("takeover reasons:", ", ".join(f"{k} {v}" for k, v in s["takeover_reasons"].items()) or "-")
    if s["failed_seeds"]:
        print("failed seeds:", s["failed_seeds"])


def run_episodes(args: argparse.Namespace, config: SimulatedOperatorConfig, tmp: Path) -> list[dict]:
    env = RobosuiteEnv(
        task=args.task, horizon=args.horizon or TASK_HORIZONS[args.task], terminate_on_success=False
    )
    op = SimulatedOperator(config)
    op.attach(env)
    op.connect()
    if args.policy == ZERO:
        policy = ZeroPolicy()
    elif args.policy == RANDOM:
        policy = LoadedPolicy(save_random_policy(args.task, args.save_random or tmp, args.init_seed))
    else:
        policy = LoadedPolicy(Path(args.policy))
    episodes = []
    for seed in args.seeds or [args.seed + i for i in range(args.episodes)]:
        episode = run_episode(env, op, policy, seed, args.success_hold_frames)
        episodes.append(episode)
        if not args.quiet:
            print(
                f"seed {seed}: {'ok  ' if episode['success'] else 'FAIL'} {episode['frames']:>3} frames, "
                f"interventions {episode['interventions']}",
                file=sys.stderr,
                flush=True,
            )
    env.close()
    return episodes


def parse_override(text: str) -> tuple[str, object]:
    """``name=value`` for a ``SimulatedOperatorConfig`` field; the value is parsed as JSON if it can be."""
    name, _, value = text.partition("=")
    names = {f.name for f in dataclasses.fields(SimulatedOperatorConfig)}
    if name not in names:
        raise SystemExit(f"--operator {text}: no field {name!r} in SimulatedOperatorConfig")
    try:
        return name, json.loads(value)
    except json.JSONDecodeError:
        return name, value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="NutAssemblySquare")
    parser.add_argument("--policy", default=ZERO, help="a save_pretrained folder, 'random' or 'zero'")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=1000, help="episode i uses seed + i")
    parser.add_argument("--seeds", type=int, nargs="*", default=None, help="these seeds instead")
    parser.add_argument("--init-seed", type=int, default=0, help="torch seed of the random policy's weights")
    parser.add_argument("--horizon", type=int, default=None, help="default: the task's (400 NutAssembly)")
    parser.add_argument("--success-hold-frames", type=int, default=5)
    parser.add_argument(
        "--operator",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a SimulatedOperatorConfig field (repeatable)",
    )
    parser.add_argument(
        "--save-random",
        type=Path,
        default=None,
        help="keep the random policy in this folder (to record with it too)",
    )
    parser.add_argument(
        "--from-outcomes",
        type=Path,
        default=None,
        metavar="JSONL",
        help="summarise a record session's --outcomes_log instead of running episodes",
    )
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--quiet", action="store_true", help="no per-episode lines on stderr")
    args = parser.parse_args()
    torch.set_num_threads(1)

    config = SimulatedOperatorConfig(task=args.task, **dict(map(parse_override, args.operator)))
    start = time.perf_counter()
    if args.from_outcomes is not None:
        episodes = load_outcomes(args.from_outcomes)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            episodes = run_episodes(args, config, Path(tmp))
    summary = summarise(episodes, args, config, time.perf_counter() - start)
    print_table(summary)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
