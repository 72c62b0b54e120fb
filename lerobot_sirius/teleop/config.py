"""``--teleop.type`` choices of ``lerobot-sirius record`` and the factory that builds them.

Gated teleoperators get a registry of their own, apart from LeRobot's ``TeleoperatorConfig``: LeRobot
already registers ``keyboard`` and ``gamepad`` for its plain (ungated) teleoperators, and the record
command should offer only devices that can gate control.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any, ClassVar

from lerobot.teleoperators.config import TeleoperatorConfig

from lerobot_sirius.teleop.gated import GatedTeleoperator

# Modules that register a --teleop.type choice when imported.
TELEOP_MODULES: tuple[str, ...] = (
    "lerobot_sirius.teleop.spacemouse",
    "lerobot_sirius.teleop.keyboard",
    "lerobot_sirius.teleop.gamepad",
)
# Gated teleoperators whose configs register with LeRobot's TeleoperatorConfig: (module, choice name).
LEROBOT_REGISTERED: tuple[tuple[str, str], ...] = (("lerobot_sirius.teleop.simulated", "simulated"),)


@dataclass(kw_only=True)
class GatedTeleopConfig(TeleoperatorConfig):
    """Base of every gated teleoperator config (its own draccus choice registry)."""

    _choice_registry: ClassVar[dict[str, Any]] = {}


def register_teleoperators() -> None:
    """Import the modules that define the ``--teleop.type`` choices, so draccus can parse them."""
    for module in TELEOP_MODULES:
        importlib.import_module(module)
    for module, name in LEROBOT_REGISTERED:
        importlib.import_module(module)
        GatedTeleopConfig.register_subclass(name, TeleoperatorConfig.get_choice_class(name))


def make_gated_teleoperator(config: GatedTeleopConfig) -> GatedTeleoperator:
    """The teleoperator for ``config``: class ``<Name>`` next to ``<Name>Config`` in the same module."""
    config_cls = type(config)
    module = importlib.import_module(config_cls.__module__)
    return getattr(module, config_cls.__name__.removesuffix("Config"))(config)
