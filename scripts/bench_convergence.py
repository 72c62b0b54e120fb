"""Learning curves of pi_1: success against training samples for several ``bc_rnn`` sizes and batches.

pi_1 is trained on the README main job's 30 warm-start demonstrations of NutAssemblySquare (low-dim;
recorded exactly as ``configs/quickstart.yaml`` records them) with the quickstart's settings except
the LSTM width and the batch size, and every checkpoint whose count of training windows (steps x
batch) is on the geometric grid ``--samples`` is evaluated alone on the same ``--trials`` seeded
trials (the quickstart's evaluation seeds). A curve is one (width, batch, training seed) unit.

Each unit trains once to the largest grid point, saving a checkpoint at every grid point, and its
evaluations are cached, so the script resumes where it stopped: rerun the same command. Training
time per checkpoint is the sum of the train log's per-step update and data times (unaffected by a
stop and resume; longer when something else shares the cores: docs/benchmarks.md gives the load).
Curves trained side by side on shared cores cannot be compared by those times, so ``--timing-steps N``
adds a timing pass: every setting trains ``N`` more steps alone, one after another, with the
quickstart's torch threads (the first ``log_freq`` steps are warm-up and not counted), and the rule's
minutes are then those seconds per step times the steps to the plateau. The pass records the load
average around each timing; run it with nothing else on the machine (cached per setting).

A setting has plateaued at ``n`` samples when, for every training seed of it, success at every
larger grid point (2n, 4n, ... up to the largest) differs from success at ``n`` by less than the
smallest difference two independent 50-trial success rates can show (two-sided 5 %, power 80 %, at
the rates measured), and no larger point's outcomes differ from those at ``n`` on the same seeded
trials (exact McNemar test, two-sided 5 %: every checkpoint meets the same 50 worlds, so the paired
test sees a climb that the independent detectable difference, about 0.2 at 50 trials, hides).
Comparing with every larger point, not only with ``2n``, keeps the flat start of a curve (0 % at 16k
and 32k windows) and a slow climb of small steps from counting as a plateau.
The chosen preset is the cheapest plateaued setting (least training time to its plateau point)
within ``--budget-min`` of training; with none, the best plateau within ``--fallback-min``;
docs/benchmarks.md, "Learning curves", has the figures and the command.

    MUJOCO_GL=osmesa python scripts/bench_convergence.py --out outputs/bench/convergence \
        --json docs/results/convergence.json --plot docs/results/convergence.png
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from scipy.stats import binomtest, norm
from tqdm import tqdm

from lerobot_sirius.commands.rounds import parse_args as parse_rounds
from lerobot_sirius.evaluation import evaluate, wilson_interval
from lerobot_sirius.formatting import format_table
from lerobot_sirius.policies.bc_rnn.configuration_bc_rnn import BCRNNConfig
from lerobot_sirius.rounds.config import RoundsConfig
from lerobot_sirius.rounds.layout import RunLayout
from lerobot_sirius.rounds.stages import ensure_demos, limit_threads
from lerobot_sirius.training import TRAIN_LOG_NAME, TrainConfig, TrainDatasetConfig, train

REPO = Path(__file__).resolve().parents[1]
QUICKSTART = REPO / "configs" / "quickstart.yaml"
ALPHA, POWER = 0.05, 0.80
TIMING_LOGS = 5  # the timing pass logs this many times; the first interval is warm-up


@dataclass(frozen=True)
class Unit:
    """One learning curve: an LSTM width, a batch size and a training seed."""

    width: int
    batch: int
    seed: int

    @property
    def name(self) -> str:
        return f"w{self.width}_b{self.batch}_s{self.seed}"

    @property
    def setting(self) -> str:
        return f"w{self.width}_b{self.batch}"


def detectable_difference(p: float, n: int) -> float:
    """Smallest difference of two independent ``n``-trial success rates around ``p`` that a two-sided
    5 % test detects with 80 % power (normal approximation, rate clipped away from 0 and 1)."""
    p = min(max(p, 0.05), 0.95)
    return (norm.ppf(1 - ALPHA / 2) + norm.ppf(POWER)) * math.sqrt(2 * p * (1 - p) / n)


def paired_p(before: list[bool], after: list[bool]) -> float:
    """Two-sided exact McNemar p-value of a change in success between two checkpoints on the same trials."""
    gained = sum(not b and a for b, a in zip(before, after, strict=True))
    lost = sum(b and not a for b, a in zip(before, after, strict=True))
    return 1.0 if gained + lost == 0 else float(binomtest(gained, gained + lost, 0.5).pvalue)


def steady(low: dict, high: dict, trials: int) -> bool:
    """Success at the larger budget ``high`` is not distinguishable from that at ``low``: neither by the
    detectable difference of independent rates nor by the paired test on the same trials."""
    mean = (low["success"] + high["success"]) / 2
    close = abs(high["success"] - low["success"]) < detectable_difference(mean, trials)
    return close and paired_p(low["outcomes"], high["outcomes"]) >= ALPHA


def train_seconds(run: Path) -> dict[int, float]:
    """Cumulative training seconds at each logged step, from the train log's per-step times."""
    total, last, out = 0.0, 0, {}
    for line in (run / TRAIN_LOG_NAME).read_text().splitlines():
        row = json.loads(line)
        total += (row["steps"] - last) * (row["update_s"] + row["dataloading_s"])
        last = row["steps"]
        out[last] = total
    return out


def unit_policy(unit: Unit, quick: RoundsConfig) -> BCRNNConfig:
    """The quickstart's ``bc_rnn`` policy at the unit's LSTM width."""
    return BCRNNConfig(preset="cpu", rnn_hidden_dim=unit.width, optimizer_lr=quick.policy.optimizer_lr,
                       device="cpu", push_to_hub=False)  # fmt: skip


def train_unit(unit: Unit, args: argparse.Namespace, demos: Path) -> Path:
    """Train (or finish training) one unit, a checkpoint at every grid point; returns its folder."""
    run = args.out / "runs" / unit.name
    steps = [s // unit.batch for s in args.samples]
    if (run / "done").exists():
        return run
    resume = (run / "checkpoints" / "last").is_dir()
    quick = parse_rounds([f"--config_path={QUICKSTART}"])
    train(TrainConfig(
        dataset=TrainDatasetConfig(root=demos), policy=None if resume else unit_policy(unit, quick),
        output_dir=run, steps=steps[-1], batch_size=unit.batch, seed=quick.train.seed + 1 + 1000 * unit.seed,
        resume=resume, save_freq=steps[0], log_freq=steps[0],
    ))  # fmt: skip
    for checkpoint in (run / "checkpoints").iterdir():
        if checkpoint.name.isdigit() and int(checkpoint.name) not in steps:
            shutil.rmtree(checkpoint)
    (run / "done").touch()
    return run


def time_setting(unit: Unit, args: argparse.Namespace, demos: Path) -> dict:
    """Seconds per training step of ``unit``'s setting, trained ``--timing-steps`` steps alone (cached)."""
    cache = args.out / "timing" / f"{unit.setting}.json"
    if cache.exists():
        return json.loads(cache.read_text())
    run = args.out / "timing" / unit.setting
    shutil.rmtree(run, ignore_errors=True)
    quick = parse_rounds([f"--config_path={QUICKSTART}"])
    warmup = args.timing_steps // TIMING_LOGS
    shared_threads = torch.get_num_threads()
    torch.set_num_threads(quick.torch_threads)
    load_before = os.getloadavg()[0]
    train(TrainConfig(
        dataset=TrainDatasetConfig(root=demos), policy=unit_policy(unit, quick), output_dir=run,
        steps=args.timing_steps,
        batch_size=unit.batch, seed=quick.train.seed + 1, save_freq=args.timing_steps, log_freq=warmup,
    ))  # fmt: skip
    rows = [json.loads(line) for line in (run / TRAIN_LOG_NAME).read_text().splitlines()][1:]
    timed = {
        "step_s": float(np.mean([r["update_s"] + r["dataloading_s"] for r in rows])),
        "steps_timed": args.timing_steps - warmup, "torch_threads": torch.get_num_threads(),
        "load_before": load_before, "load_after": os.getloadavg()[0],
    }  # fmt: skip
    torch.set_num_threads(shared_threads)
    shutil.rmtree(run)
    cache.write_text(json.dumps(timed))
    return timed


def eval_cache(unit: Unit, samples: int, args: argparse.Namespace) -> Path:
    return args.out / "eval" / unit.name / f"{samples // unit.batch:06d}.json"


def evaluate_unit(unit: Unit, run: Path, args: argparse.Namespace) -> list[dict]:
    """Success of every grid checkpoint of ``unit`` on the same seeded trials (cached per checkpoint)."""
    quick = parse_rounds([f"--config_path={QUICKSTART}"])
    seconds = train_seconds(run)
    points = []
    for samples in args.samples:
        step = samples // unit.batch
        cache = eval_cache(unit, samples, args)
        if not cache.exists():
            result = evaluate(
                task=quick.env.task, policy_path=run / "checkpoints" / f"{step:06d}" / "pretrained_model",
                n_episodes=args.trials, n_workers=args.workers, seed=quick.eval.seed,
                horizon=quick.env.episode_length,
            )  # fmt: skip
            cache.parent.mkdir(parents=True, exist_ok=True)
            cache.write_text(json.dumps({
                "success_rate": result["success_rate"], "wall_s": result["wall_s"],
                "outcomes": [e["success"] for e in result["episodes"]],
            }))  # fmt: skip
        evaluated = json.loads(cache.read_text())
        wins = sum(evaluated["outcomes"])
        points.append({
            "samples": samples, "steps": step, "train_s": seconds[step], "success": wins / args.trials,
            "ci95": list(wilson_interval(wins, args.trials)), "outcomes": evaluated["outcomes"],
        })  # fmt: skip
    return points


def plateau(curves: list[list[dict]], trials: int) -> dict | None:
    """The first grid point of a setting from which no larger budget changes success by the detectable
    difference, for every seed; None where the grid shows no such point (the last point has no larger
    one to compare with)."""
    for i in range(len(curves[0]) - 1):
        if all(steady(c[i], c[j], trials) for c in curves for j in range(i + 1, len(c))):
            timed = "timed_s" in curves[0][i]
            return {
                "samples": curves[0][i]["samples"],
                "success": float(np.mean([c[i]["success"] for c in curves])),
                "train_min": float(np.mean([c[i]["timed_s" if timed else "train_s"] for c in curves])) / 60,
                "minutes_from": "timing pass" if timed else "train logs",
            }
    return None


def choose(settings: dict[str, dict], args: argparse.Namespace) -> dict:
    """The rule: the cheapest plateaued setting within the budget, else the best plateau within the
    fallback budget; settings with one training seed only are not eligible."""
    eligible = {k: v for k, v in settings.items() if v["seeds"] >= 2 and v["plateau"] is not None}
    within = {k: v for k, v in eligible.items() if v["plateau"]["train_min"] <= args.budget_min}
    if within:
        name = min(within, key=lambda k: within[k]["plateau"]["train_min"])
        return {"setting": name, "rule": f"cheapest plateau within {args.budget_min:g} min", **within[name]}
    fallback = {k: v for k, v in eligible.items() if v["plateau"]["train_min"] <= args.fallback_min}
    if fallback:
        name = max(fallback, key=lambda k: fallback[k]["plateau"]["success"])
        return {"setting": name, "rule": f"no plateau within {args.budget_min:g} min: best plateau within "
                f"{args.fallback_min:g} min", **fallback[name]}  # fmt: skip
    return {"setting": None, "rule": "no setting with two training seeds has plateaued on this grid yet"}


def summarise(results: dict[str, dict], args: argparse.Namespace) -> dict:
    by_setting: dict[str, list[str]] = {}
    for name, entry in results.items():
        by_setting.setdefault(Unit(**entry["unit"]).setting, []).append(name)
    settings = {
        setting: {"seeds": len(names), "plateau": plateau([results[n]["points"] for n in names], args.trials)}
        for setting, names in by_setting.items()
    }
    return {"settings": settings, "chosen": choose(settings, args)}


def timings(results: dict[str, dict], args: argparse.Namespace, quick: RoundsConfig) -> dict[str, dict]:
    """The timing pass over every setting with a curve (also under ``--only-report``, which trains and
    evaluates no curve: the pass can then run alone once the curves are done)."""
    units = {Unit(**e["unit"]).setting: Unit(**e["unit"]) for e in results.values()}
    timing = {}
    for setting, unit in sorted(units.items()) if args.timing_steps else []:
        layout = RunLayout(quick.output_dir)
        ensure_demos(quick, layout)
        timing[setting] = time_setting(unit, args, layout.round_dataset(0))
        tqdm.write(f"{setting}: {timing[setting]['step_s']:.4f} s per step")
    return timing


def add_timing(results: dict[str, dict], timing: dict[str, dict]) -> None:
    """Each point's training seconds at its setting's timed seconds per step (the rule's minutes)."""
    for entry in results.values():
        timed = timing.get(Unit(**entry["unit"]).setting)
        for p in entry["points"] if timed else []:
            p["timed_s"] = p["steps"] * timed["step_s"]


def table(results: dict[str, dict]) -> str:
    rows = []
    for name, entry in results.items():
        for p in entry["points"]:
            low, high = p["ci95"]
            timed = f"{p['timed_s'] / 60:.1f}" if "timed_s" in p else "-"
            rows.append([name, f"{p['samples'] // 1000}k", str(p["steps"]), f"{p['train_s'] / 60:.1f}", timed,
                         f"{p['success']:.2f}", f"{low:.2f}-{high:.2f}"])  # fmt: skip
    headers = ["unit", "samples", "steps", "logged min", "timed min", "success", "95% CI"]
    return format_table(headers, rows)


def plot(results: dict[str, dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
    for name, entry in results.items():
        points = entry["points"]
        success = np.array([p["success"] for p in points])
        errors = np.abs(np.array([p["ci95"] for p in points]).T - success)
        minutes = "timed_s" if "timed_s" in points[0] else "train_s"
        for ax, key, scale in ((axes[0], "samples", 1.0), (axes[1], minutes, 60.0)):
            x = np.array([p[key] for p in points]) / scale
            ax.errorbar(x, success, yerr=errors, marker="o", capsize=2, label=name, alpha=0.8)
    axes[0].set_xscale("log")
    axes[0].set_xlabel("training windows seen (steps x batch)")
    axes[1].set_xscale("log")
    axes[1].set_xlabel("training minutes (2-core CPU; from the timing pass where it ran)")
    axes[0].set_ylabel("success (50 seeded trials, 95 % Wilson CI)")
    axes[1].legend(fontsize=7, ncol=2)
    fig.suptitle("pi_1 on 30 NutAssemblySquare demos (low-dim), bc_rnn cpu preset by LSTM width and batch")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def plateau_file(results: dict[str, dict], summary: dict, demos: Path) -> dict:
    """Each setting's plateau, in the form ``lerobot_sirius/rounds/plateau.py`` reads for the banner."""
    quick = parse_rounds([f"--config_path={QUICKSTART}"])
    frames = json.loads((demos / "meta" / "info.json").read_text())["total_frames"]
    settings = []
    for setting, entry in summary["settings"].items():
        unit = next(Unit(**r["unit"]) for r in results.values() if Unit(**r["unit"]).setting == setting)
        plateau = entry["plateau"]
        settings.append({
            "task": quick.env.task, "num_demos": quick.warm_start.num_demos, "demo_frames": frames,
            "rnn_num_layers": BCRNNConfig(preset="cpu").rnn_num_layers, "rnn_hidden_dim": unit.width,
            "optimizer_lr": quick.policy.optimizer_lr, "batch_size": unit.batch,
            "plateau_samples": plateau["samples"] if plateau else None, "training_seeds": entry["seeds"],
            "largest_samples": max(p["samples"] for r in results.values() for p in r["points"]),
        })  # fmt: skip
    source = 'scripts/bench_convergence.py (docs/benchmarks.md, "Learning curves")'
    return {"source": source, "settings": settings}


def units_of(args: argparse.Namespace) -> list[Unit]:
    """Seed 0 of every width and batch, then the extra seeds of ``--extra-seeds`` settings."""
    units = [Unit(w, b, 0) for w in args.widths for b in args.batches]
    for setting in args.extra_seeds:
        width, batch = (int(x[1:]) for x in setting.split("_"))
        units += [Unit(width, batch, s) for s in range(1, args.seeds)]
    return units


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("outputs/bench/convergence"))
    parser.add_argument("--widths", type=int, nargs="+", default=[64, 128, 256, 400])
    parser.add_argument("--batches", type=int, nargs="+", default=[64, 128])
    grid = [16_000 * 2**i for i in range(7)]
    parser.add_argument("--samples", type=int, nargs="+", default=grid, help="grid of training windows")
    parser.add_argument("--extra-seeds", nargs="*", default=[], metavar="wW_bB",
                        help="settings trained with --seeds training seeds, e.g. w256_b64")  # fmt: skip
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--trials", type=int, default=50)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--torch-threads", type=int, default=None,
                        help="torch threads for training (default: the quickstart's)")  # fmt: skip
    parser.add_argument(
        "--timing-steps",
        type=int,
        default=0,
        help="time every setting alone for this many steps (0: minutes from the train logs)",
    )
    parser.add_argument("--budget-min", type=float, default=10.0)
    parser.add_argument("--fallback-min", type=float, default=30.0)
    parser.add_argument("--only-report", action="store_true",
                        help="no training or evaluation of curves (the timing pass still runs)")  # fmt: skip
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--plot", type=Path, default=None)
    parser.add_argument("--plateaus", type=Path, default=None,
                        help="write the plateaus here (lerobot_sirius/rounds/plateaus.json)")  # fmt: skip
    args = parser.parse_args()
    args.samples = sorted(args.samples)
    threads = [] if args.torch_threads is None else [f"--torch_threads={args.torch_threads}"]
    quick = parse_rounds([f"--config_path={QUICKSTART}", f"--output_dir={args.out / 'demos'}", *threads])
    limit_threads(quick)
    results = {}
    for unit in tqdm(units_of(args), desc="units", unit="curve"):
        run = args.out / "runs" / unit.name
        if args.only_report and not all(eval_cache(unit, n, args).exists() for n in args.samples):
            continue  # not yet trained and evaluated at every grid point
        if not args.only_report:
            ensure_demos(quick, RunLayout(quick.output_dir))
            start = time.perf_counter()
            train_unit(unit, args, RunLayout(quick.output_dir).round_dataset(0))
            tqdm.write(f"{unit.name}: trained ({time.perf_counter() - start:.0f} s this sitting)")
        points = evaluate_unit(unit, run, args)
        results[unit.name] = {"unit": vars(unit), "points": points}
        curve = ", ".join(f"{p['samples'] // 1000}k {p['success']:.2f}" for p in points)
        tqdm.write(f"{unit.name}: {curve}")
    timing = timings(results, args, quick)
    add_timing(results, timing)
    summary = summarise(results, args) | {"timing": timing} if results else {}
    print(table(results))
    print(json.dumps(summary, indent=2))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        command = vars(args) | {key: str(getattr(args, key)) for key in ("out", "json", "plot", "plateaus")}
        args.json.write_text(json.dumps({"command": command, "units": results, **summary}, indent=2))
    if args.plot and results:
        plot(results, args.plot)
    if args.plateaus and summary:
        demos = RunLayout(quick.output_dir).round_dataset(0)
        args.plateaus.write_text(json.dumps(plateau_file(results, summary, demos), indent=2) + "\n")


if __name__ == "__main__":
    main()
