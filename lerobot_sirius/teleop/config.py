"""``--teleop.type`` choices of ``lerobot-sirius record`` and the factory that builds them.

Gated teleoperators get a registry of their own, apart from LeRobot's ``TeleoperatorConfig``: LeRobot
already registers ``keyboard`` and ``gamepad`` for its plain (ungated) teleoperators, and the record
command should offer only devices that can gate control.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from enum import StrEnum
from typing import Any, ClassVar

import draccus
from lerobot.teleoperators.config import TeleoperatorConfig

from lerobot_sirius.teleop.gated import GatedTeleoperator


class Attention(StrEnum):
    """What an operator watches (``--teleop.attention`` of the simulated operator)."""

    ALWAYS = "always"
    # Only during a help request and ``attention_frames`` after it (or while it drives).
    ON_REQUEST = "on_request"


@dataclass(kw_only=True)
class GatedTeleopConfig(TeleoperatorConfig, draccus.ChoiceRegistry):
    """Base of every gated teleoperator config (its own draccus choice registry).

    ``draccus.ChoiceRegistry`` is named as a direct base because draccus 0.11 (LeRobot 0.7) treats a
    class as a choice type only then; draccus 0.10 finds it through ``TeleoperatorConfig`` as well.
    """

    _choice_registry: ClassVar[dict[str, Any]] = {}


def waits_for_requests(teleop: TeleoperatorConfig) -> bool:
    """Whether an operator watches only when the robot asks for help: the simulated operator's
    ``attention``; a person at a device watches every frame."""
    return getattr(teleop, "attention", Attention.ALWAYS) == Attention.ON_REQUEST


def make_gated_teleoperator(config: GatedTeleopConfig) -> GatedTeleoperator:
    """The teleoperator for ``config``: its ``device_class()`` where it has one, else class ``<Name>``
    next to ``<Name>Config`` in the same module."""
    config_cls = type(config)
    if hasattr(config_cls, "device_class"):
        return config_cls.device_class()(config)
    module = importlib.import_module(config_cls.__module__)
    return getattr(module, config_cls.__name__.removesuffix("Config"))(config)
