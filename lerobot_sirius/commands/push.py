"""``lerobot-sirius push``: a round or memory dataset, or a trained policy, to a hub.

``--dataset.root=DIR --dataset.repo_id=USER/NAME`` pushes a dataset (with a card stating rounds, class
shares and workload); ``--policy.path=DIR --policy.repo_id=USER/NAME`` pushes a ``pretrained_model``
folder. ``HF_ENDPOINT`` selects the hub, ``HF_TOKEN`` (or ``huggingface-cli login``) the account.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import draccus

from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.hub import push_dataset, push_policy
from lerobot_sirius.references import DatasetRef, PolicyRef


@dataclass
class PushConfig:
    dataset: DatasetRef = field(default_factory=DatasetRef)
    policy: PolicyRef = field(default_factory=PolicyRef)
    # Branch to push to (created if missing); default: main.
    branch: str | None = None
    private: bool = False
    # Datasets only: also upload the camera videos.
    push_videos: bool = True


def push(cfg: PushConfig) -> str:
    """Push what the flags name; returns the repo URL."""
    if (cfg.dataset.root is None) == (cfg.policy.path is None):
        raise SiriusDataError("give exactly one of --dataset.root=DIR or --policy.path=DIR")
    if cfg.dataset.root is not None:
        if not cfg.dataset.repo_id:
            raise SiriusDataError("--dataset.repo_id=USER/NAME is required to push a dataset")
        return push_dataset(cfg.dataset.root, cfg.dataset.repo_id, cfg.branch, cfg.private, cfg.push_videos)
    if not cfg.policy.repo_id:
        raise SiriusDataError("--policy.repo_id=USER/NAME is required to push a policy")
    return push_policy(cfg.policy.path, cfg.policy.repo_id, cfg.branch, cfg.private)


def main(argv: list[str]) -> int:
    cfg = draccus.parse(config_class=PushConfig, args=argv)
    print(f"pushed to {push(cfg)}")
    return 0
