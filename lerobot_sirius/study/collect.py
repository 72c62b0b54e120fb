"""Read what a study's finished stages produced: per-round rows and per-trial outcomes of every run,
and the variants' results (the report computes every statistic from these)."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

from lerobot_sirius.rounds.layout import RunLayout
from lerobot_sirius.study.config import StudyConfig
from lerobot_sirius.study.plan import Kind, Stage, StudyLayout, build_plan

# Per-trial outcomes of one evaluation: trial seed (the initial state) -> success.
Outcomes = dict[int, bool]


@dataclass(frozen=True)
class RunResult:
    """One finished rounds run: its ``results.json`` rows and, per row, the report trials' outcomes."""

    name: str
    root: Path
    rows: list[dict]
    outcomes: list[Outcomes]


def trial_outcomes(evaluation: Path) -> Outcomes:
    """Outcomes of the reported (best) checkpoint of one policy evaluation file."""
    report = json.loads(evaluation.read_text())["report"][0]
    return {int(e["seed"]): bool(e["success"]) for e in report["episodes"]}


def read_run(name: str, root: Path) -> RunResult:
    layout = RunLayout(root)
    rows = json.loads(layout.results.read_text())["rounds"]
    outcomes = [trial_outcomes(layout.eval_result(row["round"] + 1)) for row in rows]
    return RunResult(name, root, rows, outcomes)


def finished_stages(cfg: StudyConfig) -> list[Stage]:
    """The finished stages of the whole study (whatever ``--only`` selects this time)."""
    markers = RunLayout(cfg.output_dir)
    return [stage for stage in build_plan(dataclasses.replace(cfg, only=None)) if markers.done(stage.name)]


def method_runs(cfg: StudyConfig) -> dict[str, dict[int, RunResult]]:
    """Finished method runs: method -> seed -> run."""
    layout, runs = StudyLayout(cfg.output_dir), {}
    for stage in finished_stages(cfg):
        if stage.kind is Kind.METHOD:
            run = read_run(stage.name, layout.run(stage.name))
            runs.setdefault(stage.params["method"], {})[stage.params["seed"]] = run
    return runs


def reaction_runs(cfg: StudyConfig) -> dict[int, RunResult]:
    """Finished reaction-delay runs: delay in frames -> run."""
    layout = StudyLayout(cfg.output_dir)
    return {
        stage.params["frames"]: read_run(stage.name, layout.run(stage.name))
        for stage in finished_stages(cfg)
        if stage.kind is Kind.REACTION
    }


def variant_results(cfg: StudyConfig) -> dict[str, tuple[Stage, dict]]:
    """Finished ablation variants: name -> (stage, what its marker recorded)."""
    markers = RunLayout(cfg.output_dir)
    return {
        stage.name: (stage, markers.info(stage.name))
        for stage in finished_stages(cfg)
        if stage.kind is Kind.VARIANT
    }
