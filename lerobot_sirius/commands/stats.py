"""``lerobot-sirius stats``: class counts, P(c), P*(c), w(c) and workload metrics of a dataset.

The report is :func:`lerobot_sirius.data.stats.compute_stats`; this command prints it as tables or,
with ``--json``, as one JSON object.
"""

from __future__ import annotations

import json

import draccus

from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.data.stats import StatsConfig, compute_stats
from lerobot_sirius.formatting import fmt, format_table


def render(report: dict) -> str:
    """Human-readable tables of a ``stats`` report."""
    out = [
        f"{report['dataset']}: {report['frames']} frames, {report['episodes']} episodes, "
        f"scheme={report['scheme']}"
    ]
    sampled = report.get("sampled")
    headers = ["class", "frames", "P(c)", "P*(c)", "w(c)"] + (["sampled"] if sampled else [])
    rows = []
    for c in DataClass:
        entry = report["classes"][c.label]
        row = [c.label, entry["frames"], entry["share"], entry["target"], entry["weight"]]
        rows.append(row + ([sampled[c.label]] if sampled else []))
    out += ["", format_table(headers, rows)]
    if report["handover_frames"]:
        out.append(f"handover frames (weight 0, not in P(c)): {report['handover_frames']}")
    out += [f"warning: {line}" for line in report["warnings"]]
    round_rows = []
    for r, entry in report["rounds"].items():
        w = entry["workload"]
        shares = [entry["classes"][c.label]["share"] for c in DataClass]
        round_rows.append(
            [
                int(r),
                entry["episodes"],
                entry["frames"],
                *shares,
                w["intervention_ratio"],
                w["intervention_frequency"],
                w["mean_intervention_length"],
                w["team_success_rate"],
            ]
        )
    headers = [
        "round",
        "episodes",
        "frames",
        *(f"P({c.label})" for c in DataClass),
        "intv ratio",
        "intv freq",
        "intv len",
        "team success",
    ]
    out += ["", "per round (each round alone as the memory):", format_table(headers, round_rows)]
    w = report["workload"]
    out += [
        "",
        "workload (deployment episodes): " + ", ".join(f"{k}={fmt(v)}" for k, v in w.items()),
    ]
    return "\n".join(out)


def main(argv: list[str]) -> int:
    cfg = draccus.parse(config_class=StatsConfig, args=argv)
    report = compute_stats(cfg)
    print(json.dumps(report) if cfg.json else render(report))
    return 0
