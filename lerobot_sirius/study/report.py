"""What a study reports (docs/study.md, "Outputs"): ``study.json``, ``report.md``, plots, ``study.rrd``.

Every number is computed from the finished stages only, so a partial study gives a partial report;
``stages`` in ``study.json`` says which parts are missing.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Hashable
from pathlib import Path

import numpy as np

from lerobot_sirius.data.workload import WORKLOAD_METRICS
from lerobot_sirius.formatting import shown_path
from lerobot_sirius.rounds.config import Method
from lerobot_sirius.rounds.layout import write_atomic
from lerobot_sirius.statistics import (
    DIFFERENCE,
    NON_NEGATIVE,
    RATE,
    detectable_over_seeds,
    detectable_pooled,
    paired_difference,
    t_interval,
)
from lerobot_sirius.study.collect import (
    Outcomes,
    RunResult,
    finished_stages,
    method_runs,
    reaction_runs,
    variant_results,
)
from lerobot_sirius.study.config import Part, StudyConfig
from lerobot_sirius.study.figures import write_plots, write_recording
from lerobot_sirius.study.markdown import markdown
from lerobot_sirius.study.plan import Stage, StudyLayout, build_plan
from lerobot_sirius.study.provenance import commit, config_identity, machine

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
            **{key: per_round(by_seed, key) for key in WORKLOAD_METRICS},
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
                {key: row[key] for key in ("round", "success_rate", "success_ci", *WORKLOAD_METRICS)}
                for row in run.rows
            ],
        }
        for frames, run in sorted(reactions.items())
    ]
    return out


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
