"""Scripted experts per task and the ``make_expert`` factory (robosuite is imported on first use)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.experts.style import ExpertStyleConfig

if TYPE_CHECKING:
    from lerobot_sirius.experts.base import ExpertConfig, ScriptedExpert


def expert_classes() -> dict[str, type[ScriptedExpert]]:
    """Tasks that have a scripted expert, and its class."""
    from lerobot_sirius.experts.lift import LiftExpert
    from lerobot_sirius.experts.nut_assembly import NutAssemblySquareExpert

    return {"Lift": LiftExpert, "NutAssemblySquare": NutAssemblySquareExpert}


def make_expert(task: str, seed: int | None = None, config: ExpertConfig | None = None) -> ScriptedExpert:
    """The scripted expert of ``task``; ``config`` overrides its style ranges and constants."""
    classes = expert_classes()
    if task not in classes:
        known = sorted(classes)
        raise SiriusDataError(f"--env.task={task!r} has no scripted expert; experts exist for {known}")
    return classes[task](config, seed)


__all__ = ["ExpertStyleConfig", "make_expert"]
