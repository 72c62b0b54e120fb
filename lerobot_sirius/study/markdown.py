"""``report.md``: the study's summary (``report.py``) as markdown tables (docs/study.md, "Outputs")."""

from __future__ import annotations

from lerobot_sirius.data.workload import WORKLOAD_METRICS
from lerobot_sirius.formatting import fmt
from lerobot_sirius.statistics import Estimate
from lerobot_sirius.study.config import Part


def learning_markdown(flags: dict) -> list[str]:
    if not flags["measured"]:
        return ["Still learning: not measured (each policy's evaluation had one checkpoint; "
                "`eval.checkpoints: last_k` measures it).", ""]  # fmt: skip
    named = ", ".join(flags["flagged"]) if flags["flagged"] else "none"
    return [f"Still learning (the last checkpoint above the earliest of the last ones evaluated, paired "
            f"95 % interval above 0): {named}.", ""]  # fmt: skip


def interval_text(mean: float | None, ci: list | tuple | None) -> str:
    if mean is None:
        return "-"
    return f"{mean:.2f}" if ci is None else f"{mean:.2f} [{ci[0]:.2f}, {ci[1]:.2f}]"


def estimate_text(entry: dict) -> str:
    return Estimate(entry["mean"], entry["low"], entry["high"], entry["n"]).text()


def seeds_text(per_seed: dict) -> str:
    return ", ".join("-" if v is None else f"{v:.2f}" for v in per_seed.values())


def table(headers: list[str], rows: list[list[str]]) -> list[str]:
    return [
        "| " + " | ".join(headers) + " |",
        "|" + "---|" * len(headers),
        *("| " + " | ".join(row) + " |" for row in rows),
        "",
    ]


def difference_table(first: str, differences: dict[str, list[dict]]) -> list[str]:
    """One row per name and round of ``round_difference`` entries: pooled, over seeds, per seed."""
    rows = [
        [
            name,
            str(e["round"]),
            estimate_text(e["pooled"]),
            estimate_text(e["over_seeds"]),
            seeds_text(e["per_seed"]),
        ]
        for name, entries in differences.items()
        for e in entries
    ]
    return table([first, "round", "pooled trials", "over seeds", "per seed"], rows)


def methods_markdown(methods: dict) -> list[str]:
    lines = [
        "## Methods over rounds",
        "",
        "Autonomous success of the policy trained after each round (round 0: pi_1 on the demos), mean over "
        "seeds with its 95 % t interval; then each seed's rate with its Wilson interval.",
        "",
    ]
    per_method = methods["per_method"]
    rows = []
    for method, summary in per_method.items():
        for entry in summary["success"]:
            cells = [interval_text(v, entry["per_seed_ci95"][seed]) for seed, v in entry["per_seed"].items()]
            rows.append([method, str(entry["round"]), estimate_text(entry), "; ".join(cells)])
    lines += table(["method", "round", "success", "per seed"], rows)
    lines += [
        "### Paired differences",
        "",
        "Sirius minus each method on the same initial states: pooled over every paired trial, and over the "
        "per-seed differences.",
        "",
    ]
    lines += difference_table("difference", methods["paired"])
    lines += [
        "### Gain over pi_1",
        "",
        "Each method's policy after round r minus the pi_1 of the same seed (its round 0: the shared warm "
        "start, or IQL's own), on the same initial states.",
        "",
    ]
    lines += difference_table("method", methods["gain_over_pi_1"])
    lines += [
        "### Workload",
        "",
        "Per deployment round: intervention ratio (INTV share of the deployed frames), interventions per "
        "episode, mean intervention length (frames); mean over seeds with the t interval. BC-RNN and IQL "
        "learn from Sirius's rounds, so their workload is Sirius's.",
        "",
    ]
    rows = []
    for method, summary in per_method.items():
        for i, entry in enumerate(summary["intervention_ratio"]):
            if entry["round"] == 0:
                continue
            cells = [estimate_text(summary[key][i]) for key in WORKLOAD_METRICS]
            rows.append([method, str(entry["round"]), *cells])
    lines += table(["method", "round", "intervention ratio", "per episode", "length"], rows)
    return lines


def ablations_markdown(ablations: dict) -> list[str]:
    lines = [
        "## Ablations",
        "",
        "One seed; every variant evaluated on the same trials, compared with its reference on those trials "
        "(paired difference with its t interval). A variant's success is its last checkpoint's (Wilson "
        "interval) or, under `eval.checkpoints: last_k`, the mean of its last checkpoints (t interval over "
        "the trial states).",
        "",
    ]
    for part in (Part.MEMORY, Part.P_INTV, Part.CLASSES, Part.MODES):
        entry = ablations[part.value]
        if not entry["variants"]:
            lines += [f"### {part.value}", "", "not run yet", ""]
            continue
        lines += [f"### {part.value} (reference: {entry['reference']})", ""]
        rows = []
        for v in entry["variants"]:
            conv = v["convergence"] or {}
            diff = v.get("paired_vs_reference")
            rows.append(
                [
                    v["variant"],
                    f"{v['weighting']['p_intv']:.3f}",
                    str(v["memory"]["capacity"] or "all"),
                    interval_text(v["success_rate"], v["success_ci95"]),
                    "-" if diff is None else estimate_text(diff),
                    fmt(conv.get("steps_to_90pct_success")),
                    fmt(conv.get("steps_to_90pct_of_final")),
                    ", ".join(f"{c} {w:.2f}" for c, w in v["class_weights"].items()),
                ]
            )
        lines += table(
            [
                "variant",
                "P*(intv)",
                "capacity",
                "success [95 %]",
                "minus reference",
                "steps to 90 %",
                "steps to 90 % of final",
                "w(c)",
            ],
            rows,
        )
    lines += ["### reaction delay", ""]
    rows = [
        [
            str(r["reaction_frames"]),
            str(row["round"]),
            interval_text(row["success_rate"], row["success_ci"]),
            interval_text(row["intervention_ratio"], None),
            interval_text(row["mean_intervention_length"], None),
        ]
        for r in ablations[Part.REACTION.value]
        for row in r["rounds"]
    ]
    if not rows:
        return [*lines, "not run yet", ""]
    lines += table(["reaction frames", "round", "success", "intervention ratio", "intervention length"], rows)
    return lines


def markdown(summary: dict) -> str:
    s = summary["stages"]
    lines = [
        f"# Study: {summary['title']}",
        "",
        f"Command: `{summary['command']}`  ",
        f"Machine: {summary['machine']}  ",
        f"Commit: {summary['commit']}, config sha256 {summary['config_sha256'][:16]}  ",
        f"Stages finished: {s['finished']} of {s['total']}"
        + (f" (missing: {', '.join(s['missing'])})" if s["missing"] else "")
        + "  ",
        *(
            [f"From the archive {s['archive']} (earlier sittings): {', '.join(s['from_archive'])}"]
            if s["from_archive"]
            else []
        ),
        "",
        *summary["sensitivity_lines"],
        f"  measured between-seed sd of success so far: {fmt(summary['measured_seed_sd'], 3)} "
        f"(the pilot assumed {summary['sensitivity']['pilot_seed_sd']:.3f})",
        "",
    ]
    lines += learning_markdown(summary["still_learning"])
    lines += methods_markdown(summary["methods"])
    lines += ablations_markdown(summary["ablations"])
    return "\n".join(lines) + "\n"
