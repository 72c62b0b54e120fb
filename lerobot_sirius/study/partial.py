"""Unfinished stages carried over sittings: what a stage that a sitting stopped had done, kept in the
archive so that the next sitting resumes it there instead of starting it again (docs/study.md,
"Sittings").

A method stage of a converged study runs longer than one sitting, so without this it would never
finish on a machine whose output folder does not survive. ``--archive`` keeps, in
``<--partial_store>/<name>/``, the folder of each stage that has started and not finished, as the
stage itself would resume from it, and records the place in the archive's index. The store is not the
archive: an archive is small and kept (often in a repository), while a snapshot is tens of megabytes
that change every sitting and are dropped when the stage finishes. The snapshot holds:

- its finished inner stages (round datasets, trained and evaluated policies, their markers) and the
  evaluations of single checkpoints that a stopped evaluation had finished;
- of each policy, only the checkpoints a later step reads: the one a round deploys and ``last`` of a
  trained policy, the last ones its evaluation reads while it is not evaluated, and, while it still
  trains, its latest checkpoint with the optimizer state that training resumes from;
- no memories (the run rebuilds them from its round datasets, deterministically), plots or recordings;
- nothing a method or reaction stage copied from its warm start (its demos, pi_1, their markers): the
  archive carries that warm start's data, and restoring lays the snapshot over a copy of it.

The snapshot is taken only while no study runs in the output folder (the run's lock is held), at the
end of a run, stopped or not, and by ``--report_only``. A stage restored from it resumes exactly as it
would have in the folder it was taken from; once the stage finishes and is archived, its snapshot is
dropped. Nothing measured is measured again: a finished evaluation is read back, not rerun. A
snapshot the store no longer holds (another machine, a cleared cache) is reported, and its stage
starts again.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import shutil
import time
from pathlib import Path

from lerobot.utils.constants import CHECKPOINTS_DIR, LAST_CHECKPOINT_LINK

from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.rounds.config import Method
from lerobot_sirius.rounds.layout import RunLayout, write_atomic
from lerobot_sirius.rounds.stages import eval_stage, train_stage
from lerobot_sirius.study.archive import (
    ARCHIVE_FILE,
    NOT_CARRIED,
    copy_into_place,
    read_index,
    relink_last_checkpoints,
)
from lerobot_sirius.study.config import StudyConfig
from lerobot_sirius.study.jobs import copy_run, rounds_config, variant_evaluated
from lerobot_sirius.study.plan import Kind, Stage, StudyLayout, build_plan, warm_start_name
from lerobot_sirius.study.provenance import machine

PARTIAL_DIR = "partial"
STORE_DIGITS = 16  # of the config's sha256 naming the default store
TRAINING_STATE = "training_state"
# A snapshot keeps the optimizer state of a policy that still trains; the rest is as for finished data.
PARTIAL_NOT_CARRIED = tuple(p for p in NOT_CARRIED if p != TRAINING_STATE)
# Inner markers a run rebuilds itself (its memories) rather than read from a snapshot.
REBUILT_MARKERS = "memory_round_"


def partial_store(cfg: StudyConfig, digest: str) -> Path:
    """Where this study's snapshots go: ``--partial_store``, else a folder of the user's cache."""
    if cfg.partial_store is not None:
        return Path(cfg.partial_store)
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return cache / "lerobot-sirius" / PARTIAL_DIR / digest[:STORE_DIGITS]


def snapshot_places(cfg: StudyConfig, digest: str, name: str, entry: dict) -> list[Path]:
    """Where stage ``name``'s snapshot may be: this sitting's store (a store carried to this machine),
    then the place the archive recorded."""
    return list(dict.fromkeys([partial_store(cfg, digest) / name, Path(entry["stored_at"])]))


def find_snapshot(cfg: StudyConfig, digest: str, name: str, entry: dict) -> Path | None:
    return next((p for p in snapshot_places(cfg, digest, name, entry) if p.is_dir()), None)


def _steps(policy_run: Path) -> list[Path]:
    checkpoints = policy_run / CHECKPOINTS_DIR
    return sorted(p for p in checkpoints.iterdir() if p.name.isdigit()) if checkpoints.is_dir() else []


def _last(policy_run: Path) -> Path | None:
    link = policy_run / CHECKPOINTS_DIR / LAST_CHECKPOINT_LINK
    return link.resolve() if link.is_dir() else None


def _policy_needs(
    policy_run: Path, trained: bool, evaluated: set[Path] | None, read: int | None
) -> set[Path]:
    """The step folders of one policy that a later step reads (see the module docstring): ``evaluated``
    are those its finished evaluation kept (None while it is not evaluated), ``read`` how many of the
    last ones an evaluation reads (None: all)."""
    last = _last(policy_run)
    if not trained:
        return {last} if last is not None else set()
    if evaluated is not None:
        return evaluated | ({last} if last is not None else set())
    steps = _steps(policy_run)
    return {p.resolve() for p in (steps if read is None else steps[-read:])}


def needed_checkpoints(cfg: StudyConfig, stage: Stage, folder: Path) -> tuple[set[Path], set[Path]]:
    """The step folders (resolved) a snapshot of ``folder`` keeps, and those of them whose training goes
    on (their optimizer state is kept as well)."""
    layout = RunLayout(folder)
    if stage.kind is Kind.VARIANT:
        read = variant_evaluated(cfg, stage)
        runs = [(folder / "policy", layout.done("train"), None, read)]
    else:
        seed = stage.params.get("seed", cfg.ablations.seed)
        method = stage.params.get("method", Method.SIRIUS)
        read = rounds_config(cfg, seed, method, folder).eval.evaluated_last()
        runs = []
        for policy_run in sorted((folder / "policies").glob("policy_???")):
            k = int(policy_run.name.removeprefix("policy_"))
            evaluated = None
            if layout.done(eval_stage(k)):
                evaluated = {layout.deployed_policy(k).resolve().parent}
            runs.append((policy_run, layout.done(train_stage(k)), evaluated, read))
    kept, training = set(), set()
    for policy_run, trained, evaluated, n in runs:
        needs = _policy_needs(policy_run, trained, evaluated, n)
        kept |= needs
        training |= set() if trained else needs
    return kept, training


def started_from(cfg: StudyConfig, stage: Stage) -> Path | None:
    """The warm start a stage's run starts as a copy of (in the output folder), or None."""
    if stage.kind not in (Kind.METHOD, Kind.REACTION) or stage.params.get("method") == Method.IQL:
        return None
    return StudyLayout(cfg.output_dir).run(warm_start_name(stage.params.get("seed", cfg.ablations.seed)))


def inherited(cfg: StudyConfig, stage: Stage) -> set[str]:
    """The entries two levels down (``rounds/round_000``, ``policies/policy_001``, ``stages/<marker>``,
    ...) a stage's folder copied from its warm start; a snapshot leaves them out, since the archive
    carries that warm start's data, and restoring lays the snapshot over a copy of it."""
    warm_start = started_from(cfg, stage)
    if warm_start is None or not warm_start.is_dir():
        return set()
    return {str(p.relative_to(warm_start)) for p in warm_start.glob("*/*")}


def has_progress(cfg: StudyConfig, stage: Stage, folder: Path) -> bool:
    """Whether ``folder`` holds work of its own: a finished inner stage beyond those it started with,
    or a policy that is training from a checkpoint."""
    markers = {f"stages/{p.name}" for p in (folder / "stages").glob("*.json")
               if not p.stem.startswith(REBUILT_MARKERS)}  # fmt: skip
    return bool(markers - inherited(cfg, stage)) or bool(needed_checkpoints(cfg, stage, folder)[1])


def _snapshot(cfg: StudyConfig, stage: Stage, folder: Path, target: Path) -> None:
    """Copy what resuming ``folder`` needs into ``target``."""
    kept, training = needed_checkpoints(cfg, stage, folder)
    copied = inherited(cfg, stage)

    def ignore(where: str, names: list[str]) -> set[str]:
        here = Path(where)
        ignored = set(shutil.ignore_patterns(*PARTIAL_NOT_CARRIED)(where, names))
        ignored |= {n for n in names if str((here / n).relative_to(folder)) in copied}
        ignored |= {n for n in names if n.startswith(REBUILT_MARKERS) and here.name == "stages"}
        if here.name == CHECKPOINTS_DIR:
            ignored |= {n for n in names if (here / n).is_symlink() or (here / n).resolve() not in kept}
        if TRAINING_STATE in names and here.resolve() not in training:
            ignored.add(TRAINING_STATE)
        return ignored

    copy_into_place(folder, target, ignore)


def save_partial(cfg: StudyConfig, digest: str, commit: str | None) -> list[str]:
    """Snapshot every started, unfinished stage of the output folder into the archive and drop the
    snapshots of archived stages; returns the names snapshotted. Call it only while no run uses the
    output folder."""
    index = read_index(cfg.archive, digest)
    partial = index.setdefault("partial", {})
    markers, saved, store = RunLayout(cfg.output_dir), [], partial_store(cfg, digest)
    for stage in build_plan(dataclasses.replace(cfg, only=None)):
        target, folder = store / stage.name, StudyLayout(cfg.output_dir).folder(stage)
        if stage.name in index["stages"]:
            if stage.name in partial:
                for place in snapshot_places(cfg, digest, stage.name, partial.pop(stage.name)):
                    shutil.rmtree(place, ignore_errors=True)
        elif not markers.done(stage.name) and folder.is_dir() and has_progress(cfg, stage, folder):
            onto = started_from(cfg, stage) if inherited(cfg, stage) else None
            _snapshot(cfg, stage, folder, target)
            partial[stage.name] = {
                "stored_at": str(target.resolve()),
                "from": str(folder),
                "onto": None if onto is None else onto.name,
                "saved": time.strftime("%Y-%m-%d %H:%M:%S"),
                "saved_commit": commit,
                "saved_on": machine(),
                "finished_inner_stages": sorted(p.stem for p in (target / "stages").glob("*.json")),
            }
            saved.append(stage.name)
    if not partial:
        index.pop("partial")
        with contextlib.suppress(OSError):  # only once empty: a store given by the user may hold more
            store.rmdir()
    cfg.archive.mkdir(parents=True, exist_ok=True)  # a first sitting may have archived nothing
    write_atomic(cfg.archive / ARCHIVE_FILE, json.dumps(index, indent=2, sort_keys=True))
    return saved


def to_resume(cfg: StudyConfig, digest: str, todo: list[Stage]) -> tuple[list[str], list[str]]:
    """The stages to run that the archive records a snapshot of and the output folder lacks: those
    whose snapshot is in its store (to resume), and those whose snapshot is gone (to start again)."""
    if cfg.archive is None:
        return [], []
    partial = read_index(cfg.archive, digest).get("partial", {})
    recorded = [
        s.name for s in todo if s.name in partial and not StudyLayout(cfg.output_dir).folder(s).exists()
    ]
    held = [name for name in recorded if find_snapshot(cfg, digest, name, partial[name]) is not None]
    return held, [name for name in recorded if name not in held]


def restore_partial(cfg: StudyConfig, digest: str, names: list[str]) -> None:
    """Put the snapshots of stages ``names`` into the output folder (laid over a copy of the warm start
    they started from, which the output folder holds by then), with the paths their files recorded
    rewritten and LeRobot's ``last`` links made again."""
    if not names:
        return
    partial = read_index(cfg.archive, digest)["partial"]
    stages = {stage.name: stage for stage in build_plan(dataclasses.replace(cfg, only=None))}
    for name in names:
        folder, onto = StudyLayout(cfg.output_dir).folder(stages[name]), partial[name].get("onto")
        warm_start = None if onto is None else StudyLayout(cfg.output_dir).run(onto)
        snapshot = find_snapshot(cfg, digest, name, partial[name])
        if warm_start is not None and not warm_start.is_dir():
            raise SiriusDataError(f"{snapshot}: it was saved over {onto}, which {cfg.output_dir} lacks")
        copy_run(snapshot, folder, Path(partial[name]["from"]), onto=warm_start)
        relink_last_checkpoints(folder)
