"""What a study reports (docs/study.md, "Outputs"): ``study.json``, ``report.md``, plots, ``study.rrd``.

Every number is computed from the finished stages only, so a partial study gives a partial report;
``stages`` in ``study.json`` says which parts are missing.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import platform
import subprocess
from collections.abc import Hashable
from pathlib import Path

import draccus
import numpy as np
import rerun as rr
from matplotlib.figure import Figure

from lerobot_sirius.compat import NEW_CONFIG_FIELD_DEFAULTS
from lerobot_sirius.formatting import fmt, shown_path
from lerobot_sirius.recording.config import FleetConfig
from lerobot_sirius.rounds.config import Method, RoundsRiskConfig
from lerobot_sirius.rounds.layout import write_atomic
from lerobot_sirius.statistics import (
    DIFFERENCE,
    NON_NEGATIVE,
    RATE,
    Estimate,
    detectable_over_seeds,
    detectable_pooled,
    paired_difference,
    t_interval,
)
from lerobot_sirius.study.archive import last_memory_labels
from lerobot_sirius.study.collect import (
    Outcomes,
    RunResult,
    finished_stages,
    method_runs,
    reaction_runs,
    variant_results,
)
from lerobot_sirius.study.config import Part, StudyConfig
from lerobot_sirius.study.plan import Stage, StudyLayout, build_plan
from lerobot_sirius.teleop.simulated import SimulatedOperatorConfig
from lerobot_sirius.viz.layout import TimelineLayout
from lerobot_sirius.viz.timelines import log_timelines

# Settings that change how or where a study runs, not what it computes: left out of the config's
# hash (``base.pace`` only feeds the banner's run-time estimate).
RUN_CONTROLS = (
    "jobs", "launcher", "ray", "only", "dry_run", "report_only", "archive", "output_dir", "base.output_dir",
    "base.pace", "base.deployment.workers",
)  # fmt: skip


def encoded_default(config: type, name: str | None = None) -> object:
    """A config's default (or one field's default) as the hash sees it: encoded, through JSON."""
    value = config() if name is None else {f.name: f for f in dataclasses.fields(config)}[name].default
    return json.loads(json.dumps(draccus.encode(value), default=str))


# Settings added after studies were archived, with the value that computes what a study computed before
# they existed: left out of the hash while they hold it, so those archives stay valid (a test checks
# the committed archive against its config).
ADDED_SETTINGS: dict[str, object] = {
    "base.train.epochs": None, "base.train.max_steps": None, "base.eval.last_k": 3,
    "base.risk": encoded_default(RoundsRiskConfig),
    "base.teleop.attention": encoded_default(SimulatedOperatorConfig, "attention"),
    "base.teleop.attention_frames": encoded_default(SimulatedOperatorConfig, "attention_frames"),
    "base.fleet": encoded_default(FleetConfig),
}  # fmt: skip
WORKLOAD = ("intervention_ratio", "intervention_frequency", "mean_intervention_length")
# The range each reported quantity lies in (its intervals are clipped to it).
BOUNDS = {
    "success_rate": RATE,
    "intervention_ratio": RATE,
    "intervention_frequency": NON_NEGATIVE,
    "mean_intervention_length": NON_NEGATIVE,
}


def sensitivity_numbers(cfg: StudyConfig) -> dict:
    """Smallest differences in success the design detects at 95 % with the pilot's power."""
    p, n_seeds = cfg.pilot, len(cfg.seeds)
    trials = cfg.base.eval.n_episodes
    return {
        "pilot_success": p.success,
        "pilot_seed_sd": p.seed_sd,
        "power": p.power,
        "methods_pooled": detectable_pooled(p.success, trials * n_seeds, p.power),
        "methods_over_seeds": detectable_over_seeds(p.seed_sd, n_seeds, p.power),
        "ablations_pooled": detectable_pooled(p.success, cfg.ablations.n_episodes, p.power),
        "method_trials": trials * n_seeds,
        "ablation_trials": cfg.ablations.n_episodes,
    }


def sensitivity(cfg: StudyConfig) -> list[str]:
    s = sensitivity_numbers(cfg)
    seeds = "-" if s["methods_over_seeds"] is None else f"{s['methods_over_seeds']:.2f}"
    return [
        f"detectable difference in success (95 %, power {s['power']:.0%}, "
        f"pilot success {s['pilot_success']:.2f}, seed sd {s['pilot_seed_sd']:.2f}):",
        f"  methods: {s['methods_pooled']:.2f} on {s['method_trials']} paired trials, "
        f"{seeds} over {len(cfg.seeds)} seeds",
        f"  ablations: {s['ablations_pooled']:.2f} on {s['ablation_trials']} paired trials (one seed)",
    ]


def measured_seed_sd(runs: dict[str, dict[int, RunResult]]) -> float | None:
    """Between-seed standard deviation of success, pooled over every method and round with two or more
    seeds (what the pilot's ``seed_sd`` assumed)."""
    variances = []
    for by_seed in runs.values():
        if len(by_seed) >= 2:
            rounds = min(len(run.rows) for run in by_seed.values())
            for r in range(rounds):
                variances.append(np.var([run.rows[r]["success_rate"] for run in by_seed.values()], ddof=1))
    return float(np.sqrt(np.mean(variances))) if variances else None


def without_release_fields(tree: object) -> object:
    """``tree`` without the fields only LeRobot 0.7's config classes have, where they hold their
    defaults (``compat.NEW_CONFIG_FIELD_DEFAULTS``), so a config hashes alike under both releases."""
    if isinstance(tree, list):
        return [without_release_fields(v) for v in tree]
    if not isinstance(tree, dict):
        return tree
    return {
        k: without_release_fields(v)
        for k, v in tree.items()
        if not (k in NEW_CONFIG_FIELD_DEFAULTS and v == NEW_CONFIG_FIELD_DEFAULTS[k])
    }


def config_identity(cfg: StudyConfig) -> tuple[dict, str]:
    """The config as JSON, and the sha256 of everything in it but ``RUN_CONTROLS``, the
    ``ADDED_SETTINGS`` that hold their neutral value, and the fields of one LeRobot release only."""
    encoded = json.loads(json.dumps(draccus.encode(cfg), default=str))
    kept = without_release_fields(encoded)
    for dotted in (*RUN_CONTROLS, *ADDED_SETTINGS):
        *parents, key = dotted.split(".")
        group = kept
        for name in parents:
            group = group.get(name, {})
        if dotted in RUN_CONTROLS or group.get(key) == ADDED_SETTINGS[dotted]:
            group.pop(key, None)
    digest = hashlib.sha256(json.dumps(kept, sort_keys=True).encode()).hexdigest()
    return encoded, digest


def machine() -> str:
    """The CPU model, cores and platform of this machine: a training on another CPU model need not
    reproduce bit for bit, so each stage's marker names where it ran."""
    cpuinfo = Path("/proc/cpuinfo")
    names = [line.split(":", 1)[1].strip() for line in cpuinfo.read_text().splitlines()
             if line.startswith("model name")] if cpuinfo.is_file() else []  # fmt: skip
    model = names[0] if names else platform.processor() or platform.machine()
    return f"{model} ({platform.machine()}), {len(os.sched_getaffinity(0))} cores, {platform.platform()}"


def commit() -> str | None:
    """The git commit of the code that wrote the report (None outside a git checkout)."""
    here = Path(__file__).resolve().parent
    done = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True)
    return done.stdout.strip() if done.returncode == 0 else None


def per_round(runs: dict[int, RunResult], key: str) -> list[dict]:
    """Per round: the mean over seeds of ``key`` with its t interval, and the per-seed values (for the
    success rate, with each seed's Wilson interval: the only interval a single seed has)."""
    rounds = min(len(run.rows) for run in runs.values())
    out = []
    for r in range(rounds):
        values = {seed: run.rows[r][key] for seed, run in sorted(runs.items())}
        entry = {"round": r, **t_interval(list(values.values()), BOUNDS[key]).as_dict(), "per_seed": values}
        if key == "success_rate":
            entry["per_seed_ci95"] = {seed: run.rows[r]["success_ci"] for seed, run in sorted(runs.items())}
        out.append(entry)
    return out


def pooled(runs: dict[int, RunResult], r: int, seeds: list[int]) -> dict[Hashable, bool]:
    return {(seed, state): ok for seed in seeds for state, ok in runs[seed].outcomes[r].items()}


def round_difference(
    a: dict[int, RunResult], ra: int, b: dict[int, RunResult], rb: int, seeds: list[int]
) -> dict:
    """Round ``ra`` of ``a`` minus round ``rb`` of ``b`` on ``seeds``: pooled over the paired trials and
    over the per-seed differences."""
    per_seed = {s: a[s].rows[ra]["success_rate"] - b[s].rows[rb]["success_rate"] for s in seeds}
    return {
        "round": ra,
        "seeds": seeds,
        "pooled": paired_difference(pooled(a, ra, seeds), pooled(b, rb, seeds)).as_dict(),
        "over_seeds": t_interval(list(per_seed.values()), DIFFERENCE).as_dict(),
        "per_seed": per_seed,
    }


def rounds_of(runs: dict[int, RunResult], seeds: list[int]) -> int:
    return min(len(runs[s].rows) for s in seeds)


def paired(a: dict[int, RunResult], b: dict[int, RunResult]) -> list[dict]:
    """Per round, a - b on the seeds both have."""
    seeds = sorted(set(a) & set(b))
    if not seeds:
        return []
    rounds = min(rounds_of(a, seeds), rounds_of(b, seeds))
    return [round_difference(a, r, b, r, seeds) for r in range(rounds)]


def gain(runs: dict[int, RunResult]) -> list[dict]:
    """Per round r >= 1, the policy after round r minus the same run's pi_1 (round 0): whether a
    method improves on where it started (docs/study.md, "Statistics")."""
    seeds = sorted(runs)
    rounds = rounds_of(runs, seeds) if seeds else 0
    return [round_difference(runs, r, runs, 0, seeds) for r in range(1, rounds)]


def methods_summary(runs: dict[str, dict[int, RunResult]]) -> dict:
    summary = {
        method: {
            "success": per_round(by_seed, "success_rate"),
            **{key: per_round(by_seed, key) for key in WORKLOAD},
        }
        for method, by_seed in runs.items()
    }
    sirius = runs.get(Method.SIRIUS.value, {})
    differences = {
        f"sirius-{m}": paired(sirius, by_seed) for m, by_seed in runs.items() if m != Method.SIRIUS
    }
    gains = {method: gain(by_seed) for method, by_seed in runs.items()}
    return {"per_method": summary, "paired": differences, "gain_over_pi_1": gains}


def learning_flags(runs: dict[str, dict[int, RunResult]], variants: dict[str, tuple[Stage, dict]]) -> dict:
    """Per method stage, each policy's still-learning flag, and per ablation variant its policy's
    (``eval.checkpoints: last_k``; None where its evaluation had one checkpoint), and the policies
    flagged, by stage and policy name."""
    stages = {
        f"{method}_seed_{seed}": [row.get("still_learning") for row in run.rows]
        for method, by_seed in runs.items()
        for seed, run in sorted(by_seed.items())
    }
    flagged = [f"{stage} pi_{r + 1}" for stage, flags in stages.items() for r, f in enumerate(flags) if f]
    ablations = {name: info["final"].get("still_learning") for name, (_, info) in variants.items()}
    flagged += [name for name, flag in ablations.items() if flag]
    measured = any(f is not None for flags in [*stages.values(), list(ablations.values())] for f in flags)
    return {"stages": stages, "variants": ablations, "flagged": flagged, "measured": measured}


def learning_markdown(flags: dict) -> list[str]:
    if not flags["measured"]:
        return ["Still learning: not measured (each policy's evaluation had one checkpoint; "
                "`eval.checkpoints: last_k` measures it).", ""]  # fmt: skip
    named = ", ".join(flags["flagged"]) if flags["flagged"] else "none"
    return [f"Still learning (the last checkpoint above the earliest of the last ones evaluated, paired "
            f"95 % interval above 0): {named}.", ""]  # fmt: skip


def variant_outcomes(info: dict) -> Outcomes:
    """A variant's per-trial outcomes: success per trial seed, or under ``last_k`` each state's mean
    over the checkpoints evaluated."""
    return {int(e["seed"]): e["success"] for e in info["final"]["episodes"]}


def variant_row(name: str, info: dict, reference: tuple[str, Outcomes] | None) -> dict:
    final = info["final"]
    row = {
        "variant": name,
        "success_rate": final["success_rate"],
        "success_ci95": final["success_ci95"],
        "step": final["step"],
        "weighting": info["weighting"],
        "memory": info["memory"],
        "convergence": info["convergence"],
        "curve": info["curve"],
        "class_weights": {c: v["weight"] for c, v in info["classes"].items()},
    }
    if reference is not None and reference[0] != name:
        row["paired_vs_reference"] = paired_difference(variant_outcomes(info), reference[1]).as_dict()
    return row


def ablations_summary(cfg: StudyConfig, finished: dict[str, tuple[Stage, Path]]) -> dict:
    variants = variant_results(finished)
    outcomes = {name: variant_outcomes(info) for name, (_, info) in variants.items()}
    references = {
        Part.MEMORY: "memory_base",
        Part.P_INTV: f"modes_{cfg.base.weighting.mode}",
        Part.CLASSES: f"modes_{cfg.base.weighting.mode}",
        Part.MODES: f"modes_{cfg.base.weighting.mode}",
    }
    out: dict = {part.value: {"reference": references[part], "variants": []} for part in references}
    for name, (stage, info) in variants.items():
        ref = references[stage.part]
        reference = (ref, outcomes[ref]) if ref in outcomes else None
        out[stage.part.value]["variants"].append(variant_row(name, info, reference))
    reactions = reaction_runs(finished)
    out[Part.REACTION.value] = [
        {
            "reaction_frames": frames,
            "preintv_frames": cfg.ablations.reaction_preintv_frames,
            "rounds": [
                {key: row[key] for key in ("round", "success_rate", "success_ci", *WORKLOAD)}
                for row in run.rows
            ],
        }
        for frames, run in sorted(reactions.items())
    ]
    return out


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
            cells = [estimate_text(summary[key][i]) for key in WORKLOAD]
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


def save(fig: Figure, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def band_of(entry: dict) -> tuple[float, float] | None:
    """The band drawn around a mean: its t interval over seeds, or with one seed that seed's Wilson
    interval (success only; None where neither exists)."""
    if entry["low"] is not None:
        return entry["low"], entry["high"]
    per_seed = list(entry.get("per_seed_ci95", {}).values())
    return tuple(per_seed[0]) if len(per_seed) == 1 else None


def plot_rounds(per_method: dict, key: str, ylabel: str, path: Path) -> None:
    """One line per method (mean over seeds), its interval as a band (``band_of``), the seeds as dots."""
    fig = Figure(figsize=(6, 3.8))
    ax = fig.add_subplot()
    for i, (method, summary) in enumerate(per_method.items()):
        entries = [e for e in summary[key] if e["mean"] is not None]
        x = np.array([e["round"] for e in entries]) + (i - 1.5) * 0.04
        ax.plot(x, [e["mean"] for e in entries], marker="o", label=method)
        band = [band_of(e) for e in entries]
        if all(b is not None for b in band):
            ax.fill_between(x, [b[0] for b in band], [b[1] for b in band], alpha=0.15)
        for xi, e in zip(x, entries, strict=True):
            seeds = [v for v in e["per_seed"].values() if v is not None]
            ax.scatter([xi] * len(seeds), seeds, s=8, color=ax.lines[-1].get_color(), alpha=0.6)
    ax.set_xlabel("round")
    ax.set_xticks(sorted({e["round"] for s in per_method.values() for e in s[key]}))
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=8)
    save(fig, path)


def plot_variants(entry: dict, path: Path, x_of=None, xlabel: str = "") -> None:
    """Success of each variant with its Wilson interval: bars, or a curve over ``x_of(variant)``."""
    variants = entry["variants"]
    fig = Figure(figsize=(7, 3.8))
    ax = fig.add_subplot()
    y = np.array([v["success_rate"] for v in variants])
    err = np.array(
        [
            [v["success_rate"] - v["success_ci95"][0], v["success_ci95"][1] - v["success_rate"]]
            for v in variants
        ]
    ).T
    if x_of is None:
        ax.bar(range(len(variants)), y, yerr=err, capsize=3)
        ax.set_xticks(
            range(len(variants)),
            [v["variant"].removeprefix("memory_") for v in variants],
            rotation=45,
            ha="right",
            fontsize=8,
        )
    else:
        order = np.argsort([x_of(v) for v in variants])
        ax.errorbar(
            np.array([x_of(v) for v in variants])[order], y[order], yerr=err[:, order], marker="o", capsize=3
        )
        ax.set_xlabel(xlabel)
    ax.set_ylabel("autonomous success")
    save(fig, path)


def write_plots(summary: dict, plots: Path) -> list[Path]:
    """The plots that have data so far."""
    written = []
    per_method = summary["methods"]["per_method"]
    if per_method:
        plot_rounds(per_method, "success", "autonomous success", plots / "success_per_round.png")
        plot_rounds(per_method, "intervention_ratio", "intervention ratio", plots / "intervention_ratio.png")
        written += [plots / "success_per_round.png", plots / "intervention_ratio.png"]
    ablations = summary["ablations"]
    if ablations[Part.MEMORY.value]["variants"]:
        plot_variants(ablations[Part.MEMORY.value], plots / "memory_strategies.png")
        written.append(plots / "memory_strategies.png")
    if ablations[Part.P_INTV.value]["variants"]:
        plot_variants(
            ablations[Part.P_INTV.value], plots / "p_intv.png", lambda v: v["weighting"]["p_intv"], "P*(intv)"
        )
        written.append(plots / "p_intv.png")
    return written


def write_recording(
    cfg: StudyConfig, runs: dict[str, dict[int, RunResult]], reactions: dict, path: Path
) -> Path:
    """Intervention timelines of every deployed run (Sirius, IWR, the reaction delays) and the success
    of every method per round, in one rerun recording."""
    rec = rr.RecordingStream("lerobot_sirius_study")
    deployed = [
        (f"{m}/seed_{s}", run)
        for m in (Method.SIRIUS.value, Method.IWR.value)
        for s, run in sorted(runs.get(m, {}).items())
    ]
    deployed += [(f"reaction_{frames}", run) for frames, run in sorted(reactions.items())]
    for entity, run in deployed:
        log_timelines(rec, last_memory_labels(run.root), TimelineLayout(), entity=f"timelines/{entity}")
    for method, by_seed in runs.items():
        for seed, run in by_seed.items():
            for row in run.rows:
                rec.set_time("round", sequence=row["round"])
                rec.log(f"success/{method}/seed_{seed}", rr.Scalars(row["success_rate"]))
    aside = path.with_name(f".{path.name}.tmp")
    rec.save(aside)
    rec.flush()
    rec.disconnect()
    aside.replace(path)
    return path


def write_report(cfg: StudyConfig, command: str) -> Path:
    """Write every output from the finished stages; returns ``report.md``."""
    layout = StudyLayout(cfg.output_dir)
    encoded, digest = config_identity(cfg)
    every = build_plan(dataclasses.replace(cfg, only=None))
    finished = finished_stages(cfg, digest)
    done = set(finished)
    runs, reactions = method_runs(finished), reaction_runs(finished)
    summary = {
        "title": f"{cfg.base.env.task}, seeds {cfg.seeds}, methods {cfg.methods}, {cfg.base.rounds} rounds",
        "output_dir": shown_path(cfg.output_dir),
        "command": command,
        "machine": machine(),
        "commit": commit(),
        "config_sha256": digest,
        "config": encoded,
        "stages": {
            "finished": len(done),
            "total": len(every),
            "missing": [stage.name for stage in every if stage.name not in done],
            "from_archive": sorted(name for name, (_, root) in finished.items() if root != cfg.output_dir),
            "archive": None if cfg.archive is None else shown_path(cfg.archive),
        },
        "sensitivity": sensitivity_numbers(cfg),
        "sensitivity_lines": sensitivity(cfg),
        "measured_seed_sd": measured_seed_sd(runs),
        "methods": methods_summary(runs),
        "still_learning": learning_flags(runs, variant_results(finished)),
        "ablations": ablations_summary(cfg, finished),
    }
    cfg.output_dir.mkdir(parents=True, exist_ok=True)
    summary["plots"] = [shown_path(p) for p in write_plots(summary, layout.plots)]
    if any(runs.values()) or reactions:
        summary["recording"] = shown_path(write_recording(cfg, runs, reactions, cfg.output_dir / "study.rrd"))
    write_atomic(cfg.output_dir / "study.json", json.dumps(summary, indent=2, default=str))
    return write_atomic(cfg.output_dir / "report.md", markdown(summary))
