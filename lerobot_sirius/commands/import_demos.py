"""``lerobot-sirius import``: a dataset recorded with ``lerobot-record`` becomes round-0 Sirius demos,
one recorded with LeRobot 0.7's ``lerobot-rollout --strategy.type=dagger`` becomes round ``--round``,
and a robomimic HDF5 file (``--from=robomimic --input=FILE.hdf5``) becomes a round dataset."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path

import draccus

from lerobot_sirius.data.importing import import_dagger_round, import_demonstrations, is_dagger_dataset
from lerobot_sirius.data.round_dataset import DEFAULT_PREINTV_FRAMES, read_episodes
from lerobot_sirius.errors import SiriusDataError, check_choice
from lerobot_sirius.references import DatasetRef, OutputRef


class Source(StrEnum):
    """What ``--from`` names: a LeRobotDataset (the default) or a robomimic HDF5 file."""

    LEROBOT = "lerobot"
    ROBOMIMIC = "robomimic"


# ``from`` is a Python keyword, so the flag ``--from`` fills the field ``from_``.
FROM_FLAG, FROM_FIELD = "--from", "--from_"


@dataclass
class ImportConfig:
    # --from=lerobot (a LeRobotDataset: --dataset.*) or --from=robomimic (an HDF5 file: --input).
    from_: str = Source.LEROBOT.value
    # The recorded dataset: --dataset.root, or --dataset.repo_id in LeRobot's cache.
    dataset: DatasetRef = field(default_factory=DatasetRef)
    # The robomimic HDF5 file (--from=robomimic).
    input: Path | None = None
    # Where the round dataset is written (--output.root; --output.repo_id defaults to local/<folder>).
    output: OutputRef = field(default_factory=OutputRef)
    # The round a DAgger dataset (or a labelled robomimic file without 'round') becomes; demos are 0.
    round: int | None = None
    # ROBOT frames before each intervention that become PREINTV (labelled datasets).
    preintv_frames: int = DEFAULT_PREINTV_FRAMES
    # robomimic: import only the demos of this filter key (mask/<name>, e.g. train).
    filter_key: str | None = None
    # robomimic: the observation keys to import, in order (default: every low-dim and image key).
    obs_keys: list[str] | None = None
    # robomimic: store cameras as videos (false: as PNG images in the parquet files).
    video: bool = True

    def __post_init__(self) -> None:
        check_choice(self.from_, list(Source), FROM_FLAG)


def parse(argv: list[str]) -> ImportConfig:
    flags = [
        FROM_FIELD + arg.removeprefix(FROM_FLAG) if arg.startswith(FROM_FLAG + "=") else arg for arg in argv
    ]
    return draccus.parse(config_class=ImportConfig, args=flags)


def summary_line(out: Path) -> str:
    """``<root>: N episodes, F frames, all DEMO, round 0`` (or ``K INTV, round R``)."""
    episodes = read_episodes(out)
    rounds = ", ".join(str(r) for r in sorted(set(episodes.round.tolist())))
    labels = "all DEMO" if episodes.is_demo.all() else f"{int(episodes.intv_frames.sum())} INTV"
    return f"{out}: {len(episodes)} episodes, {int(episodes.length.sum())} frames, {labels}, round {rounds}"


def import_robomimic_file(cfg: ImportConfig) -> Path:
    from lerobot_sirius.data.robomimic_hdf5 import import_robomimic

    if cfg.input is None:
        raise SiriusDataError("--from=robomimic needs --input=FILE.hdf5")
    return import_robomimic(
        cfg.input,
        cfg.output.root,
        cfg.output.repo_id,
        cfg.round,
        cfg.preintv_frames,
        cfg.filter_key,
        cfg.obs_keys,
        cfg.video,
    )


def import_lerobot_dataset(cfg: ImportConfig) -> Path:
    root = cfg.dataset.resolve_root()
    repo_id = cfg.dataset.resolved_repo_id()
    if is_dagger_dataset(root):
        if cfg.round is None:
            raise SiriusDataError(f"{root} is a DAgger dataset: give --round=N, the deployment round it is")
        return import_dagger_round(
            root, repo_id, cfg.output.root, cfg.round, cfg.output.repo_id, cfg.preintv_frames
        )
    if cfg.round not in (None, 0):
        raise SiriusDataError(f"--round={cfg.round}: {root} has no intervention column; demos are round 0")
    return import_demonstrations(root, repo_id, cfg.output.root, cfg.output.repo_id)


def main(argv: list[str]) -> int:
    cfg = parse(argv)
    if cfg.output.root is None:
        raise SiriusDataError("give --output.root=DIR for the round dataset")
    out = import_robomimic_file(cfg) if cfg.from_ == Source.ROBOMIMIC else import_lerobot_dataset(cfg)
    print(summary_line(out))
    return 0
