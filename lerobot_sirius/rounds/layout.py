"""Where a rounds run keeps its outputs, and which of its stages have finished.

A stage (recording a round, building a memory, training or evaluating a policy) counts as finished
only once its marker ``stages/<name>.json`` exists; the marker is written last, after the stage's
outputs are complete on disk. A rerun of the same command skips finished stages and resumes an
unfinished one (a round dataset is appended to, a training run continues from its last checkpoint).
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from lerobot.utils.constants import CHECKPOINTS_DIR, LAST_CHECKPOINT_LINK, PRETRAINED_MODEL_DIR

from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.stopping import as_interruption

OUTPUTS_KEY = "outputs"


def write_atomic(path: Path, text: str) -> Path:
    """Write ``text`` next to ``path``, then rename it into place: readers see the old or the new file."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


@dataclass(frozen=True)
class RunLayout:
    root: Path

    def round_dataset(self, r: int) -> Path:
        """Round ``r``'s recorded dataset (round 0: the warm-start demonstrations)."""
        return self.root / "rounds" / f"round_{r:03d}"

    def outcomes(self, r: int) -> Path:
        """One JSON line per episode attempt of round ``r``, dropped failures and the operator's trace
        included (``record --outcomes_log``)."""
        return self.root / "rounds" / f"round_{r:03d}.outcomes.jsonl"

    def dropped(self, r: int) -> Path:
        """Round ``r``'s attempts dropped as failed, kept for the risk predictor (not for the policy)."""
        return self.root / "rounds" / f"round_{r:03d}.dropped"

    def fleet_timeline(self, r: int) -> Path:
        """Each frame's state of every robot of round ``r``'s fleet (``record --fleet.timeline``; of the
        round's last session when it was resumed)."""
        return self.root / "rounds" / f"round_{r:03d}.fleet_timeline.json"

    def memory(self, r: int) -> Path:
        """The memory after round ``r``: kept episodes of rounds 0..r, as one dataset."""
        return self.root / "memory" / f"round_{r:03d}"

    def risk_run(self, r: int) -> Path:
        """The risk predictor that round ``r`` deploys with, fitted on memory ``r - 1`` (``risk-train``)."""
        return self.root / "risk" / f"risk_{r:03d}"

    def policy_run(self, k: int) -> Path:
        """Training run of policy pi_k (LeRobot's ``checkpoints/<step>/pretrained_model`` layout)."""
        return self.root / "policies" / f"policy_{k:03d}"

    def policy(self, k: int) -> Path:
        """The final ``pretrained_model`` folder of pi_k."""
        return self.policy_run(k) / CHECKPOINTS_DIR / LAST_CHECKPOINT_LINK / PRETRAINED_MODEL_DIR

    def checkpoints(self, k: int) -> list[Path]:
        """Every saved ``pretrained_model`` folder of pi_k, in step order."""
        steps = sorted(p for p in (self.policy_run(k) / CHECKPOINTS_DIR).iterdir() if p.name.isdigit())
        return [p / PRETRAINED_MODEL_DIR for p in steps]

    def relative(self, path: Path) -> str:
        """``path`` as the run's own files name it: relative to the output folder when below it, so a
        run's results stay valid when the folder is moved or archived."""
        path = Path(path)
        return str(path.relative_to(self.root)) if path.is_relative_to(self.root) else str(path)

    def resolve(self, named: str) -> Path:
        """A path named by :meth:`relative` (an absolute one, as older runs wrote, stays as it is)."""
        return self.root / named

    def deployed_policy(self, k: int) -> Path:
        """The checkpoint of pi_k that its evaluation chose (the last one before it is evaluated)."""
        marker = self.marker(f"eval_policy_{k:03d}")
        if marker.is_file():
            return self.resolve(json.loads(marker.read_text())["deployed"])
        return self.policy(k)

    def eval_result(self, k: int) -> Path:
        return self.root / "eval" / f"policy_{k:03d}.json"

    def checkpoint_eval(self, checkpoint: Path, n_episodes: int, seed: int) -> Path:
        """One checkpoint's evaluation on ``n_episodes`` trials from ``seed``, kept as soon as it ends,
        so that a stopped evaluation of several checkpoints redoes none that had finished."""
        resolved = checkpoint.resolve()  # ``last`` names its step folder
        policy, step = resolved.parents[2].name, resolved.parents[0].name
        return self.root / "eval" / policy / f"{step}_{n_episodes}_from_{seed}.json"

    @property
    def results(self) -> Path:
        return self.root / "results.json"

    @property
    def plots(self) -> Path:
        return self.root / "plots"

    @property
    def recording(self) -> Path:
        return self.root / "rounds.rrd"

    def marker(self, stage: str) -> Path:
        return self.root / "stages" / f"{stage}.json"

    def done(self, stage: str) -> bool:
        """Whether ``stage`` finished; a marker whose outputs are gone is a one-line error."""
        marker = self.marker(stage)
        if not marker.is_file():
            return False
        try:
            outputs = json.loads(marker.read_text()).get(OUTPUTS_KEY, [])
        except json.JSONDecodeError as err:
            raise SiriusDataError(f"{marker}: damaged ({err.msg}); delete it to redo the stage") from err
        missing = [path for path in outputs if not Path(path).exists()]
        if missing:
            raise SiriusDataError(
                f"{marker}: the stage's output {missing[0]} is missing; delete the marker to redo the stage"
            )
        return True

    def info(self, stage: str) -> dict:
        """What the stage recorded about itself when it finished."""
        return json.loads(self.marker(stage).read_text())

    def finish(self, stage: str, info: dict, outputs: list[Path]) -> None:
        """Mark ``stage`` finished with the files it produced (atomically: a crash leaves either no
        marker or a whole one)."""
        path = self.marker(stage)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, json.dumps({**info, OUTPUTS_KEY: [str(p) for p in outputs]}, indent=2))

    @contextlib.contextmanager
    def running(self, stage: str) -> Iterator[None]:
        """Name ``stage`` in an :class:`Interrupted` raised while it runs (for the one-line message),
        also when a library turned the interruption into an error of its own (``as_interruption``)."""
        try:
            yield
        except Exception as error:
            stop = as_interruption(error)
            if stop is None:
                raise
            stop.during = stop.during or stage
            stop.args = (f"stopped by {stop.signal_name} during {stop.during}",)
            if stop is error:
                raise
            raise stop from error
