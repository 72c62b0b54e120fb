"""``lerobot-sirius rounds --config_path=configs/<experiment>.yaml``: warm start + R deployment rounds.

Flags override the YAML file (``--rounds=2``, ``--method=iwr``, ``--teleop.type=spacemouse``, ...).
Rerunning the same command continues after the last finished stage. ``--data.from=DIR`` trains and
evaluates on the round datasets of another run instead of recording new ones.
"""

from __future__ import annotations

import draccus

from lerobot_sirius.rounds.config import RoundsConfig
from lerobot_sirius.rounds.pipeline import run_rounds
from lerobot_sirius.rounds.report import results_table
from lerobot_sirius.teleop.config import register_teleoperators

CONFIG_PATH_FLAG = "--config_path="


def parse_args(argv: list[str]) -> RoundsConfig:
    """``RoundsConfig`` from an optional ``--config_path`` YAML file and flags (``--data.from`` accepted)."""
    register_teleoperators()
    config_path = None
    args = []
    for arg in argv:
        if arg.startswith(CONFIG_PATH_FLAG):
            config_path = arg.removeprefix(CONFIG_PATH_FLAG)
        else:
            args.append(arg.replace("--data.from=", "--data.from_dir=", 1))
    return draccus.parse(config_class=RoundsConfig, config_path=config_path, args=args)


def main(argv: list[str]) -> int:
    cfg = parse_args(argv)
    rows = run_rounds(cfg)
    print(f"\n{cfg.method} on {cfg.env.task}, results in {cfg.output_dir}:\n")
    print(results_table(rows))
    return 0
