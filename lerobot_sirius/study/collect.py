"""Read what a study's finished stages produced: per-round rows and per-trial outcomes of every run,
and the variants' results (the report computes every statistic from these), from the output folder
or the archive of earlier sittings."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

from lerobot_sirius.rounds.config import CheckpointChoice
from lerobot_sirius.rounds.layout import RunLayout
from lerobot_sirius.statistics import mean_per_state
from lerobot_sirius.study.archive import archived
from lerobot_sirius.study.config import StudyConfig
from lerobot_sirius.study.plan import Kind, Stage, StudyLayout, build_plan

# Per-trial outcomes of one evaluation: trial seed (the initial state) -> success, or under
# ``eval.checkpoints: last_k`` the state's mean success over the checkpoints evaluated.
Outcomes = dict[int, bool | float]


@dataclass(frozen=True)
class RunResult:
    """One finished rounds run: its ``results.json`` rows and, per row, the report trials' outcomes."""

    name: str
    root: Path
    rows: list[dict]
    outcomes: list[Outcomes]


def trial_outcomes(evaluation: Path) -> Outcomes:
    """Outcomes of one policy evaluation file: the reported (best) checkpoint's, or under ``last_k``
    each state's mean over the last checkpoints (whose mean is the reported success)."""
    result = json.loads(evaluation.read_text())
    if result.get("protocol") != CheckpointChoice.LAST_K:
        return {int(e["seed"]): bool(e["success"]) for e in result["report"][0]["episodes"]}
    per_checkpoint = [{int(e["seed"]): bool(e["success"]) for e in r["episodes"]} for r in result["report"]]
    return mean_per_state(per_checkpoint)


def read_run(name: str, root: Path) -> RunResult:
    layout = RunLayout(root)
    rows = json.loads(layout.results.read_text())["rounds"]
    outcomes = [trial_outcomes(layout.eval_result(row["round"] + 1)) for row in rows]
    return RunResult(name, root, rows, outcomes)


def finished_stages(cfg: StudyConfig, digest: str) -> dict[str, tuple[Stage, Path]]:
    """The finished stages of the whole study (whatever ``--only`` selects this time), each with the
    folder that holds its results: the output folder or, for a stage finished in an earlier sitting,
    the archive (``--archive``)."""
    plan = build_plan(dataclasses.replace(cfg, only=None))
    in_archive = archived(cfg.archive, digest)
    found = {}
    for stage in plan:
        if RunLayout(cfg.output_dir).done(stage.name):
            found[stage.name] = (stage, cfg.output_dir)
        elif stage.name in in_archive:
            found[stage.name] = (stage, cfg.archive)
    return found


def _runs(finished: dict[str, tuple[Stage, Path]], kind: Kind) -> list[tuple[Stage, RunResult]]:
    return [
        (stage, read_run(name, StudyLayout(root).run(name)))
        for name, (stage, root) in finished.items()
        if stage.kind is kind
    ]


def method_runs(finished: dict[str, tuple[Stage, Path]]) -> dict[str, dict[int, RunResult]]:
    """Finished method runs: method -> seed -> run."""
    runs: dict[str, dict[int, RunResult]] = {}
    for stage, run in _runs(finished, Kind.METHOD):
        runs.setdefault(stage.params["method"], {})[stage.params["seed"]] = run
    return runs


def reaction_runs(finished: dict[str, tuple[Stage, Path]]) -> dict[int, RunResult]:
    """Finished reaction-delay runs: delay in frames -> run."""
    return {stage.params["frames"]: run for stage, run in _runs(finished, Kind.REACTION)}


def variant_results(finished: dict[str, tuple[Stage, Path]]) -> dict[str, tuple[Stage, dict]]:
    """Finished ablation variants: name -> (stage, what its marker recorded)."""
    return {
        name: (stage, RunLayout(root).info(name))
        for name, (stage, root) in finished.items()
        if stage.kind is Kind.VARIANT
    }
