"""``lerobot-sirius import``: a dataset recorded with ``lerobot-record`` becomes round-0 Sirius demos,
one recorded with LeRobot 0.7's ``lerobot-rollout --strategy.type=dagger`` becomes round ``--round``."""

from __future__ import annotations

from dataclasses import dataclass, field

import draccus

from lerobot_sirius.data.importing import import_dagger_round, import_demonstrations, is_dagger_dataset
from lerobot_sirius.data.round_dataset import DEFAULT_PREINTV_FRAMES, read_episodes
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.references import DatasetRef, OutputRef


@dataclass
class ImportConfig:
    # The recorded dataset: --dataset.root, or --dataset.repo_id in LeRobot's cache.
    dataset: DatasetRef = field(default_factory=DatasetRef)
    # Where the round-0 dataset is written (--output.root; --output.repo_id defaults to local/<folder>).
    output: OutputRef = field(default_factory=OutputRef)
    # The round a DAgger dataset becomes (1 or later); demonstrations are always round 0.
    round: int | None = None
    # ROBOT frames before each intervention that become PREINTV (DAgger datasets).
    preintv_frames: int = DEFAULT_PREINTV_FRAMES


def main(argv: list[str]) -> int:
    cfg = draccus.parse(config_class=ImportConfig, args=argv)
    if cfg.output.root is None:
        raise SiriusDataError("give --output.root=DIR for the round-0 dataset")
    root = cfg.dataset.resolve_root()
    repo_id = cfg.dataset.resolved_repo_id()
    if is_dagger_dataset(root):
        if cfg.round is None:
            raise SiriusDataError(f"{root} is a DAgger dataset: give --round=N, the deployment round it is")
        out = import_dagger_round(
            root, repo_id, cfg.output.root, cfg.round, cfg.output.repo_id, cfg.preintv_frames
        )
        episodes = read_episodes(out)
        print(
            f"{out}: {len(episodes)} episodes, {int(episodes.length.sum())} frames, "
            f"{int(episodes.intv_frames.sum())} INTV, round {cfg.round}"
        )
        return 0
    if cfg.round not in (None, 0):
        raise SiriusDataError(f"--round={cfg.round}: {root} has no intervention column; demos are round 0")
    out = import_demonstrations(root, repo_id, cfg.output.root, cfg.output.repo_id)
    episodes = read_episodes(out)
    print(f"{out}: {len(episodes)} episodes, {int(episodes.length.sum())} frames, all DEMO, round 0")
    return 0
