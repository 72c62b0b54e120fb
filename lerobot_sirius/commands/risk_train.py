"""``lerobot-sirius risk-train``: fit the help-request predictor on round datasets and report it.

The work is :func:`lerobot_sirius.risk.training.train_risk`; this command prints its report as a table
or, with ``--json``, as one JSON object.
"""

from __future__ import annotations

import json

import draccus
import torch

from lerobot_sirius.formatting import format_table
from lerobot_sirius.risk.training import RiskTrainConfig, train_risk


def render(report: dict) -> str:
    """The report as one table row per horizon, with the counts of positive and negative frames."""
    headers = ["H", "AUROC", "threshold", "precision", "recall", "alarm rate", "held-out pos", "held-out neg",
               "train pos", "train neg"]  # fmt: skip
    rows = [
        [r["horizon"], r["auroc"], r["threshold"], r["precision"], r["recall"], r["alarm_rate"],
         r["held_out"]["positive"], r["held_out"]["negative"], r["train"]["positive"], r["train"]["negative"]]
        for r in report["horizons"]
    ]  # fmt: skip
    lines = [
        f"risk predictor from {', '.join(report['inputs'])}; split seed {report['split_seed']}: threshold "
        f"chosen on {report['validation_episodes']} validation episodes "
        f"({report['horizons'][0]['threshold_chosen_on'].split(', for ')[1]}), scored on "
        f"{report['held_out_episodes']} held-out episodes",
        format_table(headers, rows),
    ]
    lines += [f"H={r['horizon']}: not measured: {r['skipped']}" for r in report["horizons"] if r["skipped"]]
    if report["saved"]:
        lines.append(f"saved (H={report['saved_horizon']}): {report['saved']}")
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    cfg = draccus.parse(config_class=RiskTrainConfig, args=argv)
    torch.set_num_threads(cfg.torch_threads)
    report = train_risk(cfg)
    print(json.dumps(report) if cfg.json else render(report))
    return 0
