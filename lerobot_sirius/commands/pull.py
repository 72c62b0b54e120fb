"""``lerobot-sirius pull``: a dataset or a policy from a hub into a local folder, at a chosen revision.

``--dataset.repo_id=USER/NAME [--dataset.root=DIR]`` pulls a dataset (default root: LeRobot's cache
folder for the repo id); ``--policy.repo_id=USER/NAME --policy.path=DIR`` pulls a policy.
``--revision`` picks a branch, tag or commit (datasets default to LeRobot's codebase-version tag,
policies to main).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import draccus

from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.hub import pull_dataset, pull_policy
from lerobot_sirius.references import DatasetRef, PolicyRef


@dataclass
class PullConfig:
    dataset: DatasetRef = field(default_factory=DatasetRef)
    policy: PolicyRef = field(default_factory=PolicyRef)
    # Branch, tag or commit id to pull.
    revision: str | None = None


def pull(cfg: PullConfig) -> Path:
    """Pull what the flags name; returns the local folder."""
    if bool(cfg.dataset.repo_id) == bool(cfg.policy.repo_id):
        raise SiriusDataError("give exactly one of --dataset.repo_id=USER/NAME or --policy.repo_id=USER/NAME")
    if cfg.dataset.repo_id:
        root = cfg.dataset.resolve_root()
        pull_dataset(cfg.dataset.repo_id, root, cfg.revision)
        return root
    if cfg.policy.path is None:
        raise SiriusDataError("--policy.path=DIR is required: the folder to write the policy to")
    return pull_policy(cfg.policy.repo_id, cfg.policy.path, cfg.revision)


def main(argv: list[str]) -> int:
    cfg = draccus.parse(config_class=PullConfig, args=argv)
    print(f"pulled into {pull(cfg)}")
    return 0
