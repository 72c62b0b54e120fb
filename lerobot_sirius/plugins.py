"""Registration of every type lerobot-sirius adds to LeRobot: one function, run by ``import lerobot_sirius``.

LeRobot finds plugin types through draccus choice registries, filled when a config class is defined.
``register_all`` imports the modules that define ours:

- the policies ``bc_rnn`` and ``iql`` (``--policy.type=bc_rnn``; LeRobot then finds ``modeling_bc_rnn``
  and ``processor_bc_rnn`` next to its configuration by name);
- the env ``robosuite`` (``--env.type=robosuite``) and its gym ids ``lerobot_sirius/<task>``;
- the robot ``robosuite_sim`` (``--robot.type=robosuite_sim``);
- the gated teleoperators ``spacemouse``, ``keyboard``, ``gamepad`` and ``simulated``, and the leader
  arms ``so100_leader``, ``so101_leader``, ``koch_leader``, ``omx_leader`` and ``openarm_leader``
  (``--teleop.type=...`` of ``lerobot-sirius record`` and ``rounds``).

None of these modules imports robosuite, pynput or hidapi: the devices and the simulator are
imported when a command first uses them. LeRobot's own tools (``lerobot-train``, ``lerobot-eval``)
import the small shim distribution ``lerobot_policy_sirius`` through their third-party plugin
discovery, which imports this package, so they need no ``--*.discover_packages_path`` flag.
"""

from __future__ import annotations

import importlib

# Modules whose import registers a choice with LeRobot's or our registries, in dependency order.
REGISTERING_MODULES: tuple[str, ...] = (
    "lerobot_sirius.policies",
    "lerobot_sirius.envs",
    "lerobot_sirius.robots",
    "lerobot_sirius.teleop.spacemouse",
    "lerobot_sirius.teleop.keyboard",
    "lerobot_sirius.teleop.gamepad",
    "lerobot_sirius.teleop.simulated",
    "lerobot_sirius.teleop.leader",
)
# LeRobot's own follower arms, so that ``record --robot.type=so100_follower`` parses.
LEROBOT_ROBOT_MODULES: tuple[str, ...] = (
    "lerobot.robots.so_follower",
    "lerobot.robots.koch_follower",
    "lerobot.robots.omx_follower",
)
# Gated teleoperators whose configs also register with LeRobot's TeleoperatorConfig: (choice name).
LEROBOT_TELEOPERATORS: tuple[str, ...] = ("simulated",)

_registered = False


def register_all() -> None:
    """Import every registering module once (idempotent); cheap after the first call."""
    global _registered
    if _registered:
        return
    for module in REGISTERING_MODULES:
        importlib.import_module(module)
    from lerobot.teleoperators.config import TeleoperatorConfig

    from lerobot_sirius.teleop.config import GatedTeleopConfig

    for name in LEROBOT_TELEOPERATORS:
        if name not in GatedTeleopConfig.get_known_choices():
            GatedTeleopConfig.register_subclass(name, TeleoperatorConfig.get_choice_class(name))
    _registered = True


def register_lerobot_robots() -> None:
    """Import LeRobot's follower-arm modules so their ``--robot.type`` choices parse (record, rounds)."""
    for module in LEROBOT_ROBOT_MODULES:
        importlib.import_module(module)
