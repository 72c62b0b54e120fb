"""The risk predictor reading one frame against one reading earlier frames and the elapsed time, on
the same round datasets and the same episode splits (docs/risk.md, "Measured": "One frame or ten").

Each input setting is fitted by ``risk-train``'s own code at ``--horizon`` on the training episodes
of each split seed, its threshold chosen on the validation episodes (recall 0.8 by default, or
``--alarm-budget``), and scored once on the test episodes. A split seed draws other training,
validation and test episodes; every setting sees the same ones. Printed: test AUROC, precision,
recall, alarm rate and the validation-chosen threshold per setting and split, the mean over splits
with a 95 % t interval, and each setting minus the single frame, paired by split. Writes the JSON.

The default data is the converged study's Sirius run of seed 0 (NutAssemblySquare, rounds 1-3),
committed in the repository's archive, so the figures can be checked from a fresh clone:

    python scripts/bench_risk_inputs.py --json docs/results/risk_inputs.json
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import torch
from tqdm import tqdm

from lerobot_sirius.formatting import format_table
from lerobot_sirius.risk.training import RiskConfig, RiskDatasetConfig, RiskTrainConfig, train_risk
from lerobot_sirius.statistics import DIFFERENCE, t_interval

REPO = Path(__file__).resolve().parents[1]
ARCHIVE_RUN = REPO / "docs" / "results" / "archive_converged" / "data" / "sirius_seed_0" / "rounds"
# (name, frames read, elapsed time read)
SETTINGS = {"one frame": (1, False), "10 frames": (10, False), "10 frames + elapsed": (10, True)}
METRICS = ("auroc", "precision", "recall", "alarm_rate", "threshold")


def fit(roots: list[Path], history: int, elapsed: bool, split_seed: int, args: argparse.Namespace) -> dict:
    risk = RiskConfig(horizon=args.horizon, eval_horizons=[args.horizon], history=history, elapsed=elapsed,
                      alarm_budget=args.alarm_budget, seed=split_seed)  # fmt: skip
    report = train_risk(RiskTrainConfig(dataset=RiskDatasetConfig(roots=roots), risk=risk))
    row = report["saved_metrics"]
    return {**{k: row[k] for k in METRICS}, "split": report["split"], "held_out": row["held_out"],
            "validation": row["validation_scores"]}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--roots", type=Path, nargs="+", default=[ARCHIVE_RUN / f"round_00{r}" for r in (1, 2, 3)]
    )
    parser.add_argument("--horizon", type=int, default=20)
    parser.add_argument("--split-seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--alarm-budget", type=float, default=None)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    runs = {name: {} for name in SETTINGS}
    jobs = [(name, seed) for seed in args.split_seeds for name in SETTINGS]
    for name, seed in tqdm(jobs, desc="risk fits", unit="fit"):
        runs[name][seed] = fit(args.roots, *SETTINGS[name], seed, args)
    summary = {}
    for name, by_seed in runs.items():
        summary[name] = {k: t_interval([r[k] for r in by_seed.values()]).as_dict() for k in METRICS}
        if name != "one frame":
            for k in METRICS[:4]:
                gain = [by_seed[s][k] - runs["one frame"][s][k] for s in args.split_seeds]
                summary[name][f"{k}_minus_one_frame"] = t_interval(gain, DIFFERENCE).as_dict()
    rows = [
        [name, seed, *(r[k] for k in METRICS)]
        for name, by_seed in runs.items()
        for seed, r in by_seed.items()
    ]
    print(format_table(["inputs", "split", *METRICS], rows, 3))
    rows = []
    for name, s in summary.items():
        cells = [f"{s[k]['mean']:.3f} [{s[k]['low']:.3f}, {s[k]['high']:.3f}]" for k in METRICS[:4]]
        gains = [s.get(f"{k}_minus_one_frame") for k in ("auroc", "recall")]
        gained = [
            "-" if g is None else f"{g['mean']:+.3f} [{g['low']:+.3f}, {g['high']:+.3f}]" for g in gains
        ]
        rows.append([name, *cells, *gained])
    print(f"\nmean over {len(args.split_seeds)} splits, 95 % t interval, test episodes, H = {args.horizon}")
    headers = [
        "inputs",
        "AUROC",
        "precision",
        "recall",
        "alarm rate",
        "AUROC - one frame",
        "recall - one frame",
    ]
    print(format_table(headers, rows, 3))
    if args.json is not None:
        budget = args.alarm_budget
        report = {
            "command": "python scripts/bench_risk_inputs.py"
            + ("" if budget is None else f" --alarm-budget {budget}"),
            "roots": [str(r.relative_to(REPO)) if r.is_relative_to(REPO) else str(r) for r in args.roots],
            "horizon": args.horizon,
            "threshold_rule": "recall 0.8" if budget is None else f"alarm budget {budget}",
            "split_seeds": args.split_seeds,
            "settings": {n: {"history": h, "elapsed": e} for n, (h, e) in SETTINGS.items()},
            "summary": summary,
            "runs": runs,
        }  # fmt: skip
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
