"""A study's results archive: what the report reads from each finished stage, small enough to commit,
so that a study can be finished over sittings whose output folders do not survive (docs/study.md,
"Sittings").

The archive mirrors the output folder, without datasets or policies:

- ``stages/<name>.json``: the stage's study marker (a variant's results are in it);
- ``runs/<name>/results.json`` and ``runs/<name>/eval/policy_<k>.json``: a rounds run's rows and the
  per-trial outcomes of every evaluation, from which the paired differences are computed;
- ``runs/<name>/timelines.npz``: the frame labels of the run's deployed rounds, for ``study.rrd``;
- ``data/<name>/``: the data of a finished run that a stage not yet finished needs (a warm start's
  demos and deployed pi_1, a Sirius run's round datasets and memories), without optimizer states,
  plots or a method run's policies; it is dropped once every stage that needs it is archived;
- ``archive.json``: the config's sha256 (an archive of another config is refused) and, per stage,
  the commit that ran it (from its marker), the commit and time it was archived, and the folder its
  carried data was copied from.

An archived stage counts as finished for the report. When a stage to run needs an archived stage's
data, that data is restored into the output folder from ``data/`` or, where the archive has none,
the stage reruns there. Its archived result is never replaced: a result is measured once, not
re-rolled.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from lerobot.utils.constants import CHECKPOINTS_DIR

from lerobot_sirius.compat import update_last_checkpoint
from lerobot_sirius.data.frames import FrameLabels
from lerobot_sirius.data.round_dataset import read_labels
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.rounds.config import Method
from lerobot_sirius.rounds.layout import RunLayout, write_atomic
from lerobot_sirius.rounds.stages import ensure_memory
from lerobot_sirius.study.config import StudyConfig
from lerobot_sirius.study.jobs import copy_run, rounds_config
from lerobot_sirius.study.plan import Kind, Stage, StudyLayout, build_plan

ARCHIVE_FILE = "archive.json"
TIMELINES_FILE = "timelines.npz"
DATA_DIR = "data"
# Never carried: optimizer states (training has finished), plots, recordings, merged copies, and the
# memories, which restoring rebuilds from the round datasets (a memory repeats the rounds it keeps).
NOT_CARRIED = ("training_state", "plots", "*.rrd", "all_rounds", ".*", "memory", "memory_round_*.json")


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


def carried(archive: Path | None, digest: str) -> set[str]:
    """Names of the archived stages whose data the archive carries."""
    if archive is None:
        return set()
    return {name for name, entry in read_index(archive, digest)["stages"].items() if "data_from" in entry}


def stages_to_run(plan: list[Stage], done: set[str], in_archive: set[str], data: set[str]) -> list[Stage]:
    """The stages of ``plan`` to run: unfinished and unarchived ones, and the archived ones whose data
    a stage to run needs and the archive does not carry (``data``)."""
    names = {s.name for s in plan if s.name not in done and s.name not in in_archive}
    while True:
        needed = {d for s in plan if s.name in names for d in s.deps if d not in done and d not in data}
        if needed <= names:
            return [s for s in plan if s.name in names]
        names |= needed


def to_restore(todo: list[Stage], done: set[str], data: set[str]) -> list[str]:
    """The carried stages whose data a stage to run needs and the output folder lacks."""
    return sorted({d for s in todo for d in s.deps if d in data and d not in done})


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


def _kept_checkpoints(run: Path) -> set[Path]:
    """The step folders of a run's policies that it deployed or that ``last`` names (resolved)."""
    layout, kept = RunLayout(run), set()
    for marker in (run / "stages").glob("eval_policy_*.json"):
        k = int(marker.stem.rsplit("_", 1)[1])
        kept |= {layout.deployed_policy(k).resolve().parent, layout.policy(k).resolve().parent}
    return kept


def _carry_run(stage: Stage, run: Path, target: Path) -> None:
    """Copy what a later stage needs of ``run`` into ``target`` (made aside, then renamed into place).

    A warm start keeps its deployed pi_1 (method runs and reaction runs start from a copy of it); a
    method run keeps no policy (its dependants read only its round datasets and memories). Neither
    keeps its memories: ``restore_stages`` rebuilds them.
    """
    kept = _kept_checkpoints(run)
    skip = NOT_CARRIED + (("policies",) if stage.kind is Kind.METHOD else ())

    def ignore(folder: str, names: list[str]) -> set[str]:
        ignored = set(shutil.ignore_patterns(*skip)(folder, names))
        if Path(folder).name == CHECKPOINTS_DIR:  # ``last`` is a link: restoring makes it again
            ignored |= {n for n in names if (Path(folder) / n).is_symlink()}
            ignored |= {n for n in names if (Path(folder) / n).resolve() not in kept}
        return ignored

    copy_into_place(run, target, ignore)


def copy_into_place(source: Path, target: Path, ignore: Callable[[str, list[str]], set[str]]) -> None:
    """Replace ``target`` by a copy of ``source`` without what ``ignore`` names (``shutil.copytree``'s),
    made aside and renamed into place, so a kill leaves the old copy or the new one, never half of one."""
    aside = target.with_name(f".{target.name}.copy")
    shutil.rmtree(aside, ignore_errors=True)
    shutil.copytree(source, aside, symlinks=True, ignore=ignore)
    shutil.rmtree(target, ignore_errors=True)
    aside.rename(target)


def relink_last_checkpoints(run: Path) -> None:
    """LeRobot's ``last`` link of each restored policy (a rounds run's, or an ablation variant's), to its
    latest kept checkpoint (the archive holds no links, which would not survive every checkout)."""
    for checkpoints in [*run.glob(f"policies/*/{CHECKPOINTS_DIR}"), *run.glob(f"policy/{CHECKPOINTS_DIR}")]:
        steps = [p for p in checkpoints.iterdir() if p.name.isdigit()]
        if steps:
            update_last_checkpoint(max(steps))


def rebuild_memories(cfg: StudyConfig, stage: Stage, run: Path) -> None:
    """The memories of a restored run, rebuilt from its round datasets as the run built them (memory
    building is deterministic: the same rounds and memory settings keep the same episodes)."""
    method = stage.params.get("method", Method.SIRIUS)
    rounds = rounds_config(cfg, stage.params["seed"], method, run)
    layout = RunLayout(run)
    recorded = sorted(int(p.name.removeprefix("round_")) for p in (run / "rounds").glob("round_???"))
    for r in recorded:
        ensure_memory(rounds, layout, r, layout)


def restore_stages(cfg: StudyConfig, digest: str, names: list[str]) -> None:
    """Put the carried data and the markers of archived stages ``names`` into the output folder, with
    the paths their files recorded rewritten to the output folder, and rebuild their memories."""
    if not names:
        return
    index = read_index(cfg.archive, digest)
    markers, study = RunLayout(cfg.output_dir), StudyLayout(cfg.output_dir)
    stages = {stage.name: stage for stage in build_plan(dataclasses.replace(cfg, only=None))}
    for name in names:
        recorded = index["stages"][name]["data_from"]
        target = study.run(name)
        shutil.rmtree(target, ignore_errors=True)
        copy_run(cfg.archive / DATA_DIR / name, target, recorded_as=Path(recorded))
        relink_last_checkpoints(target)
        rebuild_memories(cfg, stages[name], target)
        marker = RunLayout(cfg.archive).marker(name).read_text().replace(recorded, str(target))
        markers.marker(name).parent.mkdir(parents=True, exist_ok=True)
        write_atomic(markers.marker(name), marker)


def _update_carried_data(cfg: StudyConfig, index: dict, plan: list[Stage]) -> None:
    """Carry the data of archived stages that an unarchived stage needs; drop data nobody needs."""
    archive, study = cfg.archive, StudyLayout(cfg.output_dir)
    needed = {d for s in plan if s.name not in index["stages"] for d in s.deps}
    for stage in plan:
        entry = index["stages"].get(stage.name)
        if entry is None:
            continue
        target = archive / DATA_DIR / stage.name
        if stage.name in needed and "data_from" not in entry and study.run(stage.name).is_dir():
            _carry_run(stage, study.run(stage.name), target)
            entry["data_from"] = str(study.run(stage.name))
        elif stage.name not in needed and "data_from" in entry:
            shutil.rmtree(target, ignore_errors=True)
            del entry["data_from"]
        write_atomic(archive / ARCHIVE_FILE, json.dumps(index, indent=2, sort_keys=True))


def export_stages(cfg: StudyConfig, digest: str, commit: str | None) -> list[str]:
    """Add the stages finished in the output folder that ``--archive`` lacks; returns their names."""
    archive = cfg.archive
    index = read_index(archive, digest)
    markers, study = RunLayout(cfg.output_dir), StudyLayout(cfg.output_dir)
    added = []
    plan = build_plan(dataclasses.replace(cfg, only=None))
    for stage in plan:
        if stage.name in index["stages"] or not markers.done(stage.name):
            continue
        if stage.kind in (Kind.METHOD, Kind.REACTION):
            _archive_run(study.run(stage.name), StudyLayout(archive).run(stage.name))
        _copy(markers.marker(stage.name), RunLayout(archive).marker(stage.name))
        index["stages"][stage.name] = {
            "ran_commit": markers.info(stage.name).get("commit"),
            "archived_commit": commit,
            "archived": time.strftime("%Y-%m-%d %H:%M:%S"),
        }
        added.append(stage.name)
        write_atomic(archive / ARCHIVE_FILE, json.dumps(index, indent=2, sort_keys=True))
    _update_carried_data(cfg, index, plan)
    return added
