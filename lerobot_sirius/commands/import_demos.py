"""``lerobot-sirius import``: a dataset recorded with ``lerobot-record`` becomes round-0 Sirius demos."""

from __future__ import annotations

from dataclasses import dataclass, field

import draccus

from lerobot_sirius.data.importing import import_demonstrations
from lerobot_sirius.data.round_dataset import read_episodes
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.references import DatasetRef, OutputRef


@dataclass
class ImportConfig:
    # The recorded dataset: --dataset.root, or --dataset.repo_id in LeRobot's cache.
    dataset: DatasetRef = field(default_factory=DatasetRef)
    # Where the round-0 dataset is written (--output.root; --output.repo_id defaults to local/<folder>).
    output: OutputRef = field(default_factory=OutputRef)


def main(argv: list[str]) -> int:
    cfg = draccus.parse(config_class=ImportConfig, args=argv)
    if cfg.output.root is None:
        raise SiriusDataError("give --output.root=DIR for the round-0 dataset")
    root = cfg.dataset.resolve_root()
    out = import_demonstrations(root, cfg.dataset.resolved_repo_id(), cfg.output.root, cfg.output.repo_id)
    episodes = read_episodes(out)
    print(f"{out}: {len(episodes)} episodes, {int(episodes.length.sum())} frames, all DEMO, round 0")
    return 0
