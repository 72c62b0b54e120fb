"""The order a study's stages run in, whatever runs them (docs/study.md, "Stages").

A stage starts once every stage it needs has its marker; a failed stage does not stop the others: the
stages that need it are skipped, the rest run, and the failures are named at the end, after the
report of what did finish. A :class:`Launcher` starts the stages (``study/launcher.py``, on local
worker processes or on Ray tasks); this loop is the same whatever runs them.
"""

from __future__ import annotations

import time
from typing import Protocol

from tqdm import tqdm

from lerobot_sirius.rounds.layout import RunLayout
from lerobot_sirius.stopping import EXIT_CODES, Interrupted
from lerobot_sirius.study.config import StudyConfig
from lerobot_sirius.study.plan import Stage, StudyLayout


class Launcher(Protocol):
    """Starts stages and reports their exit codes (0: finished, 130/143: stopped by a signal)."""

    # Stages running at once (None: as many as the launcher's resources allow).
    capacity: int | None

    def start(self, stage: Stage) -> None: ...

    def wait(self) -> list[tuple[Stage, int]]:
        """Block until at least one started stage has ended; those stages with their exit codes."""
        ...

    def stop(self) -> None:
        """Stop every stage still running."""
        ...


def run_plan(cfg: StudyConfig, todo: list[Stage], launcher: Launcher) -> str | None:
    """Run every stage of ``todo`` once its dependencies have finished; returns what failed (None when
    every stage finished). An interruption stops the running stages and is raised again."""
    markers, layout = RunLayout(cfg.output_dir), StudyLayout(cfg.output_dir)
    pending = list(todo)
    running: dict[str, float] = {}
    failed: list[str] = []
    skipped: list[str] = []
    bar = tqdm(total=len(todo), desc="study stages", unit="stage")
    try:
        while pending or running:
            for stage in [s for s in pending if set(s.deps) & set(failed + skipped)]:
                pending.remove(stage)
                skipped.append(stage.name)
                bar.write(f"skipped {stage.name}: it needs {', '.join(stage.deps)}")
            ready = [s for s in pending if all(markers.done(d) for d in s.deps)]
            free = len(ready) if launcher.capacity is None else launcher.capacity - len(running)
            for stage in ready[:free]:
                pending.remove(stage)
                launcher.start(stage)
                running[stage.name] = time.perf_counter()
                bar.write(f"started {stage.name} (log {layout.log(stage.name)})")
            if not running:
                break
            for stage, code in launcher.wait():
                minutes = (time.perf_counter() - running.pop(stage.name)) / 60
                if code in EXIT_CODES.values():
                    name = {c: n for n, c in EXIT_CODES.items()}[code]
                    raise Interrupted(name, stage.name)
                if code != 0 or not markers.done(stage.name):
                    failed.append(stage.name)
                    bar.write(f"FAILED  {stage.name} after {minutes:.1f} min: see {layout.log(stage.name)}")
                else:
                    bar.write(f"done    {stage.name} in {minutes:.1f} min")
                    bar.update(1)
    except Interrupted:
        launcher.stop()
        raise
    finally:
        bar.close()
    if not (failed or skipped):
        return None
    return (
        f"stage(s) {failed} failed ({len(skipped)} skipped after them); their logs are in "
        f"{layout.root / 'logs'}; rerun the same command to resume"
    )
