"""A study's results archive: what the report reads from each finished stage, small enough to commit,
so that a study can be finished over sittings whose output folders do not survive (docs/study.md,
"Sittings").

The archive mirrors the output folder, without datasets or policies:

- ``stages/<name>.json``: the stage's study marker (a variant's results are in it);
- ``runs/<name>/results.json`` and ``runs/<name>/eval/policy_<k>.json``: a rounds run's rows and the
  per-trial outcomes of every evaluation, from which the paired differences are computed;
- ``runs/<name>/timelines.npz``: the frame labels of the run's deployed rounds, for ``study.rrd``;
- ``archive.json``: the config's sha256 (an archive of another config is refused) and, per stage,
  the commit and time it was archived.

An archived stage counts as finished for the report, and is not run again unless a stage that is
not finished needs its data (a variant needs its Sirius run's memories), in which case it reruns in
the output folder. Its archived result is never replaced: a result is measured once, not re-rolled.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from pathlib import Path

import numpy as np

from lerobot_sirius.data.frames import FrameLabels
from lerobot_sirius.data.round_dataset import read_labels
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.rounds.layout import RunLayout, write_atomic
from lerobot_sirius.study.config import StudyConfig
from lerobot_sirius.study.plan import Kind, Stage, StudyLayout, build_plan

ARCHIVE_FILE = "archive.json"
TIMELINES_FILE = "timelines.npz"


def read_index(archive: Path, digest: str) -> dict:
    """The archive's index (empty for a new archive); one line if it holds another config's results."""
    path = archive / ARCHIVE_FILE
    if not path.is_file():
        return {"config_sha256": digest, "stages": {}}
    try:
        index = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise SiriusDataError(f"{path}: damaged ({err.msg})") from err
    if index.get("config_sha256") != digest:
        raise SiriusDataError(
            f"--archive={archive}: it holds the results of another config (sha256 "
            f"{str(index.get('config_sha256'))[:12]}..., this one is {digest[:12]}...)"
        )
    return index


def archived(archive: Path | None, digest: str) -> set[str]:
    """Names of the stages the archive holds."""
    return set() if archive is None else set(read_index(archive, digest)["stages"])


def stages_to_run(plan: list[Stage], done: set[str], in_archive: set[str]) -> list[Stage]:
    """The stages of ``plan`` to run: unfinished and unarchived ones, and the archived ones whose data
    a stage to run needs (an archive holds no datasets or policies)."""
    names = {s.name for s in plan if s.name not in done and s.name not in in_archive}
    while True:
        needed = {d for s in plan if s.name in names for d in s.deps if d not in done}
        if needed <= names:
            return [s for s in plan if s.name in names]
        names |= needed


def last_memory_labels(run: Path) -> FrameLabels:
    """Frame labels of a run's deployed rounds, from its last memory (or from its archived copy)."""
    archived_copy = run / TIMELINES_FILE
    if archived_copy.is_file():
        with np.load(archived_copy) as columns:
            return FrameLabels(**{k: columns[k] for k in columns.files})
    rows = json.loads(RunLayout(run).results.read_text())["rounds"]
    labels = read_labels(RunLayout(run).memory(len(rows) - 1))
    return labels.select(labels.round > 0)


def _copy(source: Path, target: Path) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(source, target)


def _archive_run(run: Path, target: Path) -> None:
    layout = RunLayout(run)
    _copy(layout.results, target / layout.results.name)
    for evaluation in sorted((run / "eval").glob("policy_*.json")):
        _copy(evaluation, target / "eval" / evaluation.name)
    labels = last_memory_labels(run)
    columns = {f.name: getattr(labels, f.name) for f in dataclasses.fields(labels)}
    np.savez_compressed(target / TIMELINES_FILE, **{k: v for k, v in columns.items() if v is not None})


def export_stages(cfg: StudyConfig, digest: str, commit: str | None) -> list[str]:
    """Add the stages finished in the output folder that ``--archive`` lacks; returns their names."""
    archive = cfg.archive
    index = read_index(archive, digest)
    markers, study = RunLayout(cfg.output_dir), StudyLayout(cfg.output_dir)
    added = []
    for stage in build_plan(dataclasses.replace(cfg, only=None)):
        if stage.name in index["stages"] or not markers.done(stage.name):
            continue
        if stage.kind in (Kind.METHOD, Kind.REACTION):
            _archive_run(study.run(stage.name), StudyLayout(archive).run(stage.name))
        _copy(markers.marker(stage.name), RunLayout(archive).marker(stage.name))
        index["stages"][stage.name] = {"commit": commit, "archived": time.strftime("%Y-%m-%d %H:%M:%S")}
        added.append(stage.name)
        write_atomic(archive / ARCHIVE_FILE, json.dumps(index, indent=2, sort_keys=True))
    return added
