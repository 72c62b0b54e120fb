"""``lerobot-sirius train``: LeRobot's training loop with Sirius weighting and the episode memory.

Flags follow LeRobot: ``--policy.type=bc_rnn`` trains from scratch, ``--policy.path=DIR`` fine-tunes
a saved policy (further ``--policy.*`` flags override its config), and ``--resume=true
--output_dir=DIR`` continues a run from its last checkpoint with the flags saved there (flags given
again override them, e.g. a larger ``--steps``). Several processes: launch it with ``accelerate launch
--multi_gpu --num_processes=N`` or ``torchrun --nproc_per_node=N`` (see ``lerobot_sirius.training``).
"""

from __future__ import annotations

import logging
from pathlib import Path

import draccus
from accelerate import PartialState
from lerobot.configs import parser
from lerobot.utils.constants import PRETRAINED_MODEL_DIR

from lerobot_sirius.compat import policy_config
from lerobot_sirius.training import SIRIUS_CONFIG_NAME, TrainConfig, last_checkpoint, train


def parse_config(argv: list[str]) -> TrainConfig:
    """Flags to a :class:`TrainConfig`, handling ``--policy.path`` and ``--resume`` as LeRobot does."""
    policy_path = parser.get_path_arg("policy", argv)
    overrides = parser.get_cli_overrides("policy", argv) if policy_path else []
    args = parser.filter_path_args(["policy"], argv)
    config_path = None
    resume = parser.parse_arg("resume", args)
    output_dir = parser.parse_arg("output_dir", args)
    if resume is not None and resume.lower() in ("true", "1", "yes") and output_dir:
        config_path = last_checkpoint(Path(output_dir)) / PRETRAINED_MODEL_DIR / SIRIUS_CONFIG_NAME
    cfg = draccus.parse(config_class=TrainConfig, config_path=config_path, args=args)
    if policy_path:
        cfg.policy = policy_config(policy_path, cli_overrides=overrides)
        cfg.policy.pretrained_path = Path(policy_path)
    return cfg


def main(argv: list[str]) -> int:
    cfg = parse_config(argv)
    pretrained = train(cfg)
    if PartialState().is_main_process:  # once, also when several processes train
        logging.info("last checkpoint: %s", pretrained)
        print(pretrained)
    return 0
