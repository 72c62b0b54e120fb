"""Flags that point at a dataset or a policy: ``--dataset.root``, ``--dataset.repo_id``, ``--policy.path``.

Every command names data the way LeRobot does. A local dataset is found at ``root`` if given, else in
LeRobot's cache folder for ``repo_id``; a dataset or memory that only exists locally gets the repo id
``local/<folder name>`` (LeRobot needs one, nothing is ever fetched for it).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from lerobot.utils.constants import HF_LEROBOT_HOME

from lerobot_sirius.errors import SiriusDataError

LOCAL_NAMESPACE = "local"


@dataclass
class DatasetRef:
    """``--dataset.root`` and/or ``--dataset.repo_id`` of a dataset on local disk."""

    root: Path | None = None
    repo_id: str | None = None

    def resolve_root(self) -> Path:
        """The local root: ``root`` if given, else LeRobot's cache folder for ``repo_id``."""
        return resolve_root(self.root, self.repo_id)

    def resolved_repo_id(self) -> str:
        """``repo_id``, or ``local/<folder>`` for a dataset given only by its root."""
        return self.repo_id or local_repo_id(self.resolve_root())


@dataclass
class OutputRef:
    """``--output.root`` (and optional ``--output.repo_id``) of a dataset to write."""

    root: Path | None = None
    repo_id: str | None = None


@dataclass
class PolicyRef:
    """``--policy.path`` (a LeRobot ``pretrained_model`` folder), ``--policy.repo_id`` and the device.

    Recording and evaluation load ``path`` on ``device``; push and pull move it to or from ``repo_id``.
    """

    path: Path | None = None
    repo_id: str | None = None
    device: str = "cpu"


def local_repo_id(name: str | Path) -> str:
    """The repo id of a dataset that lives only on this disk (``local/<name>``)."""
    return f"{LOCAL_NAMESPACE}/{Path(name).name}"


def resolve_root(root: str | Path | None, repo_id: str | None, flag: str = "--dataset") -> Path:
    """``root`` if given, else LeRobot's cache folder for ``repo_id``; a one-line error without both."""
    if root is not None:
        return Path(root)
    if repo_id:
        return HF_LEROBOT_HOME / repo_id
    raise SiriusDataError(f"give {flag}.root=DIR (or {flag}.repo_id=ID of a local dataset)")
