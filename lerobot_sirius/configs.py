"""Config pieces shared by several commands (draccus dataclasses, LeRobot-style flag names)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from lerobot.utils.constants import HF_LEROBOT_HOME

from lerobot_sirius.labels import SiriusDataError


@dataclass
class DatasetRef:
    """``--dataset.root`` and/or ``--dataset.repo_id`` of a dataset on local disk."""

    root: Path | None = None
    repo_id: str | None = None

    def resolve_root(self) -> Path:
        """The local root: ``root`` if given, else LeRobot's cache folder for ``repo_id``."""
        if self.root is not None:
            return Path(self.root)
        if self.repo_id:
            return HF_LEROBOT_HOME / self.repo_id
        raise SiriusDataError("give --dataset.root=DIR (or --dataset.repo_id=ID of a local dataset)")


@dataclass
class OutputRef:
    """``--output.root`` (and optional ``--output.repo_id``) of a dataset to write."""

    root: Path | None = None
    repo_id: str | None = None
