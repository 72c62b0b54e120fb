"""Scripted experts per task and the ``make_expert`` factory."""

from __future__ import annotations

from lerobot_sirius.experts.base import ExpertConfig, ExpertStyleConfig, ScriptedExpert
from lerobot_sirius.labels import SiriusDataError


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


__all__ = ["ExpertConfig", "ExpertStyleConfig", "ScriptedExpert", "make_expert"]
