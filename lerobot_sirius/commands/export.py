"""``lerobot-sirius export --to=robomimic``: a round dataset as a robomimic HDF5 file, its class labels
in the Sirius authors' per-frame keys (docs/architecture.md, "robomimic HDF5")."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path

import draccus

from lerobot_sirius.errors import SiriusDataError, check_choice
from lerobot_sirius.references import DatasetRef


class Target(StrEnum):
    """The formats ``--to`` names."""

    ROBOMIMIC = "robomimic"


@dataclass
class ExportConfig:
    to: str = Target.ROBOMIMIC.value
    # The round (or memory) dataset: --dataset.root, or --dataset.repo_id in LeRobot's cache.
    dataset: DatasetRef = field(default_factory=DatasetRef)
    # The file to write (refused if it exists).
    output: Path | None = None

    def __post_init__(self) -> None:
        check_choice(self.to, list(Target), "--to")


def main(argv: list[str]) -> int:
    from lerobot_sirius.data.robomimic_hdf5 import export_robomimic

    cfg = draccus.parse(config_class=ExportConfig, args=argv)
    if cfg.output is None:
        raise SiriusDataError("give --output=FILE.hdf5 for the robomimic file")
    summary = export_robomimic(cfg.dataset.resolve_root(), cfg.output, cfg.dataset.repo_id)
    print(
        f"{summary.output}: {summary.episodes} demos, {summary.frames} frames, "
        f"obs keys {', '.join(summary.obs_keys)}"
    )
    return 0
