"""``lerobot-sirius study --config_path=configs/study_cpu.yaml``: methods and ablations, one report.

Rerunning the same command skips finished stages (docs/study.md). ``--only=<part or stage>`` runs one
part or stage with the stages it needs, ``--dry_run`` lists the stages, ``--report_only`` reports on
what has finished (also while it runs), ``--archive=DIR`` carries the results over sittings.
``--launcher=ray`` runs the stages as Ray tasks (``--ray.address=auto`` joins a running cluster).
"""

from __future__ import annotations

from pathlib import Path

import draccus

from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.executor.local import LocalExecutor
from lerobot_sirius.executor.ray_engine import RayExecutor
from lerobot_sirius.plugins import register_lerobot_robots
from lerobot_sirius.ray_session import ray_session, retry_text
from lerobot_sirius.rounds.layout import RunLayout
from lerobot_sirius.run_lock import locked_by, run_lock
from lerobot_sirius.study.archive import (
    archived,
    carried,
    export_stages,
    restore_stages,
    stages_to_run,
    to_restore,
)
from lerobot_sirius.study.config import Launcher, StudyConfig
from lerobot_sirius.study.jobs import check_stage, stage_minutes
from lerobot_sirius.study.launcher import StageLauncher
from lerobot_sirius.study.ordering import run_plan
from lerobot_sirius.study.partial import partial_store, restore_partial, save_partial, to_resume
from lerobot_sirius.study.plan import Stage, build_plan
from lerobot_sirius.study.provenance import commit, config_identity
from lerobot_sirius.study.report import sensitivity, write_report
from lerobot_sirius.study.storage import check_storage

CONFIG_PATH_FLAG = "--config_path="


def parse_args(argv: list[str]) -> StudyConfig:
    """``StudyConfig`` from an optional ``--config_path`` YAML file and flags; the output is absolute
    (the runs' markers hold paths)."""
    register_lerobot_robots()
    config_path = next(
        (a.removeprefix(CONFIG_PATH_FLAG) for a in argv if a.startswith(CONFIG_PATH_FLAG)), None
    )
    args = [a for a in argv if not a.startswith(CONFIG_PATH_FLAG)]
    if config_path is not None and not Path(config_path).is_file():
        raise SiriusDataError(f"--config_path={config_path}: no such file")
    cfg = draccus.parse(config_class=StudyConfig, config_path=config_path, args=args)
    cfg.output_dir = Path(cfg.output_dir).resolve()
    if cfg.archive is not None:
        cfg.archive = Path(cfg.archive).resolve()
    if cfg.storage is not None:
        if "://" not in cfg.storage:  # a directory: absolute, since the stages run in other folders
            cfg.storage = str(Path(cfg.storage).resolve())
        check_storage(cfg.storage)
    return cfg


def at_once(cfg: StudyConfig) -> str:
    if cfg.launcher == Launcher.LOCAL:
        return f"{cfg.jobs} at a time"
    return f"as Ray tasks on {cfg.ray.address or 'a Ray instance started here'} ({retry_text(cfg.ray)})"


def banner(
    cfg: StudyConfig,
    digest: str,
    plan: list[Stage],
    todo: list[Stage],
    in_archive: set[str],
    restore: list[str],
    resume: list[str],
    gone: list[str],
) -> str:
    """What runs, where, for how long, and the smallest differences the design can detect."""
    part = cfg.only or "methods and every ablation"
    kept = [stage.name for stage in plan if stage.name in in_archive and stage not in todo]
    return "\n".join([
        f"lerobot-sirius study: {part} on {cfg.base.env.task}, seeds {cfg.seeds}, methods {cfg.methods}, "
        f"{cfg.base.rounds} rounds",
        f"  {len(plan)} stages, {at_once(cfg)}; output {cfg.output_dir} (rerun to resume)",
        *([f"  stages meet through --storage={cfg.storage}: no disk shared between nodes"]
          if cfg.storage else []),
        *([f"  {len(kept)} of them archived in {cfg.archive} (not run again)"] if kept else []),
        *([f"  data restored from the archive: {', '.join(restore)}"] if restore else []),
        *([f"  resumed from where an earlier sitting stopped: {', '.join(resume)}"] if resume else []),
        *([f"  started again, their snapshots in neither {partial_store(cfg, digest)} nor where the archive "
           f"recorded them: {', '.join(gone)}"]
          if gone else []),
        f"  expected run time of the {len(todo)} stages to run: about "
        f"{sum(stage_minutes(cfg, s) for s in todo) / cfg.jobs / 60:.1f} h at --base.pace",
        *(f"  {line}" for line in sensitivity(cfg)),
    ])  # fmt: skip


def run_stages(cfg: StudyConfig, todo: list[Stage]) -> str | None:
    """``todo`` in dependency order on the chosen launcher; what failed, or None."""
    if cfg.launcher == Launcher.LOCAL:
        return run_plan(cfg, todo, StageLauncher(cfg, LocalExecutor(), cfg.jobs))
    with ray_session(cfg.ray, "--launcher=ray") as ray:
        return run_plan(cfg, todo, StageLauncher(cfg, RayExecutor(ray, cfg.ray), None))


def archive_results(cfg: StudyConfig, digest: str, unfinished: bool) -> None:
    """Add the finished stages to ``--archive`` and, with ``unfinished``, snapshot the unfinished ones
    (only while no run uses the output folder)."""
    added = export_stages(cfg, digest, commit())
    print(f"archived {len(added)} stage(s) in {cfg.archive}" + (f": {', '.join(added)}" if added else ""))
    if unfinished:
        saved = save_partial(cfg, digest, commit())
        if saved:
            print(f"kept {len(saved)} unfinished stage(s) to resume in a later sitting: {', '.join(saved)}")


def main(argv: list[str]) -> int:
    cfg = parse_args(argv)
    plan = build_plan(cfg)
    digest = config_identity(cfg)[1]
    in_archive, data = archived(cfg.archive, digest), carried(cfg.archive, digest)
    markers = RunLayout(cfg.output_dir)
    done = {s.name for s in plan if markers.done(s.name)}
    todo = stages_to_run(plan, done, in_archive, data)
    restore, (resume, gone) = to_restore(todo, done, data), to_resume(cfg, digest, todo)
    print(banner(cfg, digest, plan, todo, in_archive, restore, resume, gone), flush=True)
    if cfg.dry_run:
        for stage in plan:
            check_stage(cfg, stage)
            status = "" if stage in todo else " [done]" if stage.name in done else " [archived]"
            status += " [data restored]" if stage.name in restore else ""
            status += " [resumed]" if stage.name in resume else ""
            hours = stage_minutes(cfg, stage) / 60
            print(f"  {stage.describe()} (about {hours:.1f} h at --base.pace){status}")
        return 0
    failures = None
    if not cfg.report_only:
        with run_lock(cfg.output_dir):
            restore_stages(cfg, digest, restore)
            restore_partial(cfg, digest, resume)
            try:
                failures = run_stages(cfg, todo)
            finally:  # also when stopped: what finished, and where the rest stopped, is kept
                if cfg.archive is not None:
                    archive_results(cfg, digest, unfinished=True)
    elif cfg.archive is not None:
        owner = locked_by(cfg.output_dir)
        if owner is None:
            with run_lock(cfg.output_dir):
                archive_results(cfg, digest, unfinished=True)
        else:
            archive_results(cfg, digest, unfinished=False)
            print(f"unfinished stages not kept: a run ({owner}) is using {cfg.output_dir}")
    report = write_report(cfg, " ".join(["lerobot-sirius study", *argv]))
    print(f"\nreport: {report}")
    if failures:
        raise SiriusDataError(f"study: {failures}")
    return 0
