"""``lerobot-sirius record``: demonstrations (no policy) or gated deployment (``--policy.path``).

Examples::

    lerobot-sirius record --env.type=robosuite --env.task=Lift --teleop.type=simulated \\
        --dataset.root=data/demos --dataset.num_episodes=10
    lerobot-sirius record --env.type=robosuite --env.task=Lift --teleop.type=spacemouse \\
        --policy.path=outputs/pi1 --dataset.root=data/round1 --dataset.round=1 --display_data=true
    lerobot-sirius record --robot.type=so101_follower --robot.port=/dev/ttyACM0 --robot.id=my_follower \\
        --teleop.type=so101_leader --teleop.port=/dev/ttyACM1 --teleop.id=my_leader \\
        --dataset.single_task="pick the cube" --dataset.root=data/real_demos

Prints the session summary as JSON. Exit code 130 / 143 when stopped by SIGINT / SIGTERM (the saved
episodes are kept).
"""

from __future__ import annotations

import json

import draccus

from lerobot_sirius.plugins import register_lerobot_robots
from lerobot_sirius.recording import RecordConfig, record
from lerobot_sirius.recording.loop import SIGNAL_EXIT_CODES


def parse_args(argv: list[str]) -> RecordConfig:
    """The ``RecordConfig`` of command-line flags (also used by tests and the rounds command)."""
    register_lerobot_robots()
    return draccus.parse(config_class=RecordConfig, args=argv)


def main(argv: list[str]) -> int:
    summary = record(parse_args(argv))
    print(json.dumps(summary, indent=2))
    return SIGNAL_EXIT_CODES.get(summary["stopped_by"], 0)
