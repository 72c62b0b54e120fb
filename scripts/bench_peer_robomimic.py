"""Our ``bc_rnn`` against robomimic's BC-RNN, trained on the same demonstrations and evaluated on the same
seeded trials in our robosuite environment (docs/benchmarks.md, "Against robomimic").

The demonstrations are the README main job's warm start (``configs/quickstart.yaml``: 30 scripted
NutAssemblySquare demos, low-dim), recorded exactly as that job records them, and exported with
``lerobot-sirius export --to=robomimic``. Three implementations train on them at the same window
budgets (training windows = steps x batch; a window is a sequence of 10 frames for both):

- ``ours``: the quickstart's ``bc_rnn`` (cpu preset: LSTM 2 x 400, GMM 5 modes, lr 1e-3, batch 64);
- ``robomimic_default``: robomimic's low-dim BC-RNN template at robomimic's own lr 1e-4 and batch 100,
  trained by robomimic's ``train`` entry point; only the number of steps is set, to the budget;
- ``robomimic_ours``: the same template at our preset's sizes, batch and lr (2 x 400, 64, 1e-3).

Each (implementation, training seed) trains once to the largest budget with a checkpoint at every
budget (constant learning rate in all three, so an earlier checkpoint is the run a smaller budget
would give), and each checkpoint is evaluated alone on ``--trials`` seeded trials from
``--trial_seed``, a range no setting was chosen on. Trainings and evaluations are cached under
``--out``: rerun the same command to resume (a robomimic run stopped midway starts again; its trainer
cannot resume). Work goes seed by seed, so a partial run compares the implementations on the seeds
it has. The report gives success per checkpoint with a Wilson interval, success pooled over the
seeds, and the paired difference ours minus each robomimic setting over (seed, trial) pairs with a
95 % t interval.

    MUJOCO_GL=osmesa python scripts/bench_peer_robomimic.py --out outputs/bench/peer_robomimic \
        --json docs/results/peer_robomimic.json
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from lerobot_sirius.commands.rounds import parse_args as parse_rounds
from lerobot_sirius.data.robomimic_hdf5 import export_robomimic
from lerobot_sirius.envs.configuration_robosuite import RobosuiteEnvConfig
from lerobot_sirius.evaluation import (
    ROBOMIMIC,
    EvalCommandConfig,
    EvalPolicyArgs,
    EvalSettings,
    run_eval,
    wilson_interval,
)
from lerobot_sirius.formatting import format_table
from lerobot_sirius.policies.bc_rnn.configuration_bc_rnn import PRESETS, BCRNNConfig
from lerobot_sirius.robomimic_peer import RobomimicBCRNNSettings, train_robomimic
from lerobot_sirius.rounds.config import RoundsConfig
from lerobot_sirius.rounds.layout import RunLayout
from lerobot_sirius.rounds.stages import ensure_demos, limit_threads
from lerobot_sirius.statistics import paired_difference, t_interval
from lerobot_sirius.training import TrainConfig, TrainDatasetConfig, train

REPO = Path(__file__).resolve().parents[1]
QUICKSTART = REPO / "configs" / "quickstart.yaml"
OURS, RM_DEFAULT, RM_OURS = "ours", "robomimic_default", "robomimic_ours"
IMPLEMENTATIONS = (OURS, RM_DEFAULT, RM_OURS)
# robomimic's low-dim BC-RNN template: lr 1e-4, batch 100.
ROBOMIMIC_LR, ROBOMIMIC_BATCH = 1e-4, 100
# A training seed s gives our run the quickstart's pi_1 seed for s = 0, robomimic's its default seed 1.
OURS_SEED_STRIDE = 1000


@dataclass(frozen=True)
class Unit:
    """One training run: an implementation and a training seed."""

    impl: str
    seed: int

    @property
    def name(self) -> str:
        return f"{self.impl}_s{self.seed}"


def batch_of(impl: str, quick: RoundsConfig) -> int:
    return ROBOMIMIC_BATCH if impl == RM_DEFAULT else quick.train.batch_size


def steps_at(budget: int, batch: int) -> int:
    if budget % batch:
        raise SystemExit(f"--budgets: {budget} windows is not a whole number of batches of {batch}")
    return budget // batch


def robomimic_settings(unit: Unit, quick: RoundsConfig, budgets: list[int]) -> RobomimicBCRNNSettings:
    batch = batch_of(unit.impl, quick)
    steps = [steps_at(b, batch) for b in budgets]
    if unit.impl == RM_DEFAULT:
        return RobomimicBCRNNSettings(
            steps=steps[-1], save_every_steps=steps[0], batch_size=batch, lr=ROBOMIMIC_LR, seed=unit.seed + 1
        )
    sizes = PRESETS[quick.policy.preset]
    return RobomimicBCRNNSettings(
        steps=steps[-1],
        save_every_steps=steps[0],
        batch_size=batch,
        lr=quick.policy.optimizer_lr,
        seed=unit.seed + 1,
        rnn_hidden_dim=sizes.rnn_hidden_dim,
        rnn_num_layers=sizes.rnn_num_layers,
    )


def train_unit(unit: Unit, args: argparse.Namespace, quick: RoundsConfig, demos: Path, hdf5: Path) -> dict:
    """Train one unit to the largest budget (cached); returns its checkpoint path per budget and time."""
    done = args.out / "runs" / f"{unit.name}.json"
    if done.exists():
        return json.loads(done.read_text())
    batch = batch_of(unit.impl, quick)
    start = time.perf_counter()
    if unit.impl == OURS:
        run = args.out / "runs" / unit.name
        steps = [steps_at(b, batch) for b in args.budgets]
        resume = (run / "checkpoints" / "last").is_dir()
        policy = BCRNNConfig(
            preset=quick.policy.preset,
            optimizer_lr=quick.policy.optimizer_lr,
            device="cpu",
            push_to_hub=False,
        )
        train(
            TrainConfig(
                dataset=TrainDatasetConfig(root=demos),
                policy=None if resume else policy,
                output_dir=run,
                steps=steps[-1],
                batch_size=batch,
                seed=quick.train.seed + 1 + OURS_SEED_STRIDE * unit.seed,
                resume=resume,
                save_freq=steps[0],
                log_freq=steps[0],
            )
        )
        paths = {
            b: run / "checkpoints" / f"{s:06d}" / "pretrained_model"
            for b, s in zip(args.budgets, steps, strict=True)
        }
    else:
        settings = robomimic_settings(unit, quick, args.budgets)
        by_step = train_robomimic(hdf5, args.out / "runs", unit.name, settings, args.out / f"{unit.name}.log")
        paths = {b: by_step[steps_at(b, batch)] for b in args.budgets}
    result = {
        "checkpoints": {str(b): str(p) for b, p in paths.items()},
        "batch": batch,
        "train_s": time.perf_counter() - start,
    }
    done.parent.mkdir(parents=True, exist_ok=True)
    done.write_text(json.dumps(result, indent=2))
    return result


def evaluate_checkpoint(
    unit: Unit, budget: int, path: Path, args: argparse.Namespace, quick: RoundsConfig
) -> dict:
    """Success of one checkpoint on the bench's seeded trials (cached)."""
    cache = args.out / "eval" / f"{unit.name}_{budget}.json"
    if cache.exists():
        return json.loads(cache.read_text())
    policy = EvalPolicyArgs(type=None if unit.impl == OURS else ROBOMIMIC, path=path, device="cpu")
    cfg = EvalCommandConfig(
        env=RobosuiteEnvConfig(task=quick.env.task, episode_length=args.horizon or quick.env.episode_length),
        policy=policy,
        eval=EvalSettings(n_episodes=args.trials, n_workers=args.workers, seed=args.trial_seed),
    )
    result = run_eval(cfg, progress=False)
    evaluated = {
        "outcomes": {str(e["seed"]): e["success"] for e in result["episodes"]},
        "wall_s": result["wall_s"],
        "mean_length": result["mean_episode_length"],
    }
    cache.parent.mkdir(parents=True, exist_ok=True)
    cache.write_text(json.dumps(evaluated))
    return evaluated


def point(evaluated: dict) -> dict:
    wins, n = sum(evaluated["outcomes"].values()), len(evaluated["outcomes"])
    return {
        "success": wins / n,
        "ci95": list(wilson_interval(wins, n)),
        "trials": n,
        "mean_length": evaluated["mean_length"],
    }


def pooled(results: dict, impl: str, budget: int, seeds: list[int]) -> dict[tuple[int, str], bool]:
    """Outcomes of ``impl`` at ``budget`` keyed by (training seed, trial seed)."""
    return {(s, t): ok for s in seeds for t, ok in results[Unit(impl, s).name]["evals"][str(budget)].items()}


def summarise(results: dict, args: argparse.Namespace) -> dict:
    """Per budget: each implementation's success over the seeds it has, and ours minus each robomimic."""
    seeds = [s for s in args.seeds if all(Unit(i, s).name in results for i in args.impls)]
    summary = {"seeds_complete": seeds, "budgets": {}}
    for previous, budget in zip([None, *args.budgets[:-1]], args.budgets, strict=True):
        row: dict = {}
        for impl in args.impls:
            per_seed = [results[Unit(impl, s).name]["points"][str(budget)]["success"] for s in seeds]
            outcomes = pooled(results, impl, budget, seeds) if seeds else {}
            wins = sum(outcomes.values())
            row[impl] = {
                "per_seed": per_seed,
                "pooled": wins / len(outcomes) if outcomes else None,
                "pooled_ci95": list(wilson_interval(wins, len(outcomes))) if outcomes else None,
                "over_seeds": t_interval(per_seed).as_dict(),
            }
            if seeds and previous is not None:
                row[impl]["minus_previous_budget"] = paired_difference(
                    outcomes, pooled(results, impl, previous, seeds)
                ).as_dict()
        for peer in (RM_DEFAULT, RM_OURS):
            if seeds and OURS in args.impls and peer in args.impls:
                diff = paired_difference(
                    pooled(results, OURS, budget, seeds), pooled(results, peer, budget, seeds)
                )
                row[f"ours_minus_{peer}"] = diff.as_dict()
        summary["budgets"][str(budget)] = row
    return summary


def print_tables(results: dict, summary: dict, args: argparse.Namespace) -> None:
    rows = []
    for name, unit in sorted(results.items()):
        for budget in args.budgets:
            p = unit["points"][str(budget)]
            rows.append(
                [
                    name,
                    budget // 1000,
                    p["success"],
                    f"[{p['ci95'][0]:.2f}, {p['ci95'][1]:.2f}]",
                    p["mean_length"],
                    unit["train_s"] / 60,
                ]
            )
    print(format_table(["run", "k windows", "success", "95 % Wilson", "mean length", "train min"], rows, 2))
    rows = []
    for budget, row in summary["budgets"].items():
        diffs = [row.get(f"ours_minus_{p}") for p in (RM_DEFAULT, RM_OURS)]
        text = [
            ("-" if d is None else f"{d['mean']:+.2f} [{d['low']:+.2f}, {d['high']:+.2f}]") for d in diffs
        ]
        rows.append([int(budget) // 1000, *(row[i]["pooled"] for i in args.impls), *text])
    print(f"\nseeds complete: {summary['seeds_complete']}, {args.trials} trials each")
    print(format_table(["k windows", *args.impls, "ours - rm default", "ours - rm ours"], rows, 2))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("outputs/bench/peer_robomimic"))
    parser.add_argument("--budgets", type=int, nargs="+", default=[512_000, 1_024_000])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument(
        "--impls",
        nargs="+",
        choices=IMPLEMENTATIONS,
        default=list(IMPLEMENTATIONS),
        help="which runs to train",
    )
    parser.add_argument("--trials", type=int, default=100)
    parser.add_argument("--trial_seed", type=int, default=500_000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument(
        "--demos",
        type=Path,
        default=None,
        help="a round dataset to train on (default: the quickstart's warm-start demos, recorded if missing)",
    )
    parser.add_argument(
        "--horizon", type=int, default=None, help="evaluation horizon (default: the quickstart's)"
    )
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    args.budgets = sorted(args.budgets)
    quick = parse_rounds([f"--config_path={QUICKSTART}"])
    limit_threads(quick)
    demos = args.demos
    if demos is None:
        layout = RunLayout(quick.output_dir)
        ensure_demos(quick, layout)
        demos = layout.round_dataset(0)
    hdf5 = args.out / "demos.hdf5"
    if not hdf5.exists():
        args.out.mkdir(parents=True, exist_ok=True)
        export_robomimic(demos, hdf5)
    units = [Unit(impl, seed) for seed in args.seeds for impl in args.impls]
    results = {}
    for unit in tqdm(units, desc="peer runs", unit="run"):
        trained = train_unit(unit, args, quick, demos, hdf5)
        evals = {
            str(b): evaluate_checkpoint(unit, b, Path(trained["checkpoints"][str(b)]), args, quick)
            for b in args.budgets
        }
        results[unit.name] = {
            **trained,
            "evals": {b: e["outcomes"] for b, e in evals.items()},
            "points": {b: point(e) for b, e in evals.items()},
        }
        tqdm.write(
            f"{unit.name}: "
            + ", ".join(
                f"{int(b) // 1000}k {p['success']:.2f}" for b, p in results[unit.name]["points"].items()
            )
        )
    summary = summarise(results, args)
    print_tables(results, summary, args)
    if args.json is not None:
        report = {
            "command": "python scripts/bench_peer_robomimic.py "
            + " ".join(
                f"--{k} {' '.join(map(str, v)) if isinstance(v, list) else v}"
                for k, v in vars(args).items()
                if v is not None and k not in ("out", "json", "demos")
            ),
            "task": quick.env.task,
            "demos": str(demos.name),
            "trials": args.trials,
            "trial_seed": args.trial_seed,
            "summary": summary,
            "runs": {n: {k: v for k, v in r.items() if k != "checkpoints"} for n, r in results.items()},
        }
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
