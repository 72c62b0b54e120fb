"""The stages of a study, their dependencies and where each writes (docs/study.md, "Stages").

Per seed: a warm start shared by every method (the demos and pi_1), then Sirius and IWR deploying
their own rounds from it, BC-RNN (Sirius's pi_1, trained on Sirius's rounds) and IQL (its own pi_1,
trained on Sirius's rounds). The ablations train variants on the Sirius run of ``ablations.seed``
(memory: on its last memory; P*(intv), classes, modes: on its round-1 memory) or deploy new rounds
from its warm start with another operator reaction delay.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path

from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.rounds.config import Method
from lerobot_sirius.study.config import Part, StudyConfig


class Kind(StrEnum):
    """What a stage runs (``lerobot_sirius.study.jobs``)."""

    WARM_START = "warm_start"
    METHOD = "method"
    VARIANT = "variant"
    REACTION = "reaction"


class VariantData(StrEnum):
    """Which memory of the ablation seed's Sirius run a variant trains on."""

    LAST_MEMORY = "last_memory"
    ROUND_1 = "round_1"


@dataclass(frozen=True)
class Stage:
    name: str
    part: Part
    kind: Kind
    deps: tuple[str, ...] = ()
    # What the job needs beyond the study config (seed, method, variant settings).
    params: dict = field(default_factory=dict, hash=False)

    def describe(self) -> str:
        """One line for ``--dry_run`` and the logs."""
        settings = ", ".join(f"{k}={v}" for k, v in self.params.items())
        after = f" after {', '.join(self.deps)}" if self.deps else ""
        return f"{self.name}: {self.kind} ({settings}){after}"


@dataclass(frozen=True)
class StudyLayout:
    """Folders of a study: one rounds run per method and seed, one folder per ablation variant."""

    root: Path

    def run(self, name: str) -> Path:
        return self.root / "runs" / name

    def variant(self, name: str) -> Path:
        return self.root / "variants" / name

    def folder(self, stage: Stage) -> Path:
        """Where a stage keeps its outputs: a rounds run, or an ablation variant's folder."""
        return self.variant(stage.name) if stage.kind is Kind.VARIANT else self.run(stage.name)

    def log(self, name: str) -> Path:
        return self.root / "logs" / f"{name}.log"

    @property
    def plots(self) -> Path:
        return self.root / "plots"


def warm_start_name(seed: int) -> str:
    return f"warm_start_seed_{seed}"


def method_name(method: str, seed: int) -> str:
    return f"{method}_seed_{seed}"


def share_tag(share: float) -> str:
    """``0.15`` -> ``15pct`` (stage names stay plain)."""
    return f"{round(share * 100)}pct"


def method_stages(cfg: StudyConfig) -> list[Stage]:
    stages = []
    for s in cfg.seeds:
        warm, sirius = warm_start_name(s), method_name(Method.SIRIUS, s)
        stages.append(Stage(warm, Part.METHODS, Kind.WARM_START, params={"seed": s}))
        # BC-RNN starts from a copy of the warm start too; IQL trains its own pi_1 on Sirius's demos.
        needs = {Method.SIRIUS: (warm,), Method.IWR: (warm,), Method.BC: (warm, sirius)}
        for method in cfg.methods:
            deps = needs.get(method, (sirius,))
            name = method_name(method, s)
            stages.append(Stage(name, Part.METHODS, Kind.METHOD, deps, {"seed": s, "method": method}))
    return stages


def variant(name: str, part: Part, source: str, data: VariantData, **settings) -> Stage:
    return Stage(name, part, Kind.VARIANT, (source,), {"data": data.value, **settings})


def ablation_stages(cfg: StudyConfig) -> list[Stage]:
    a = cfg.ablations
    sirius, warm = method_name(Method.SIRIUS, a.seed), warm_start_name(a.seed)
    stages = [variant("memory_base", Part.MEMORY, sirius, VariantData.LAST_MEMORY)]
    for share in a.memory.capacities:
        for strategy in a.memory.strategies:
            stages.append(
                variant(
                    f"memory_{strategy}_{share_tag(share)}",
                    Part.MEMORY,
                    sirius,
                    VariantData.LAST_MEMORY,
                    strategy=strategy,
                    share=share,
                )
            )
    for i in range(a.p_intv_steps):
        stages.append(variant(f"p_intv_step_{i}", Part.P_INTV, sirius, VariantData.ROUND_1, p_intv_step=i))
    for name in a.classes:
        stages.append(variant(f"classes_no_{name}", Part.CLASSES, sirius, VariantData.ROUND_1, as_robot=name))
    for mode in a.modes:
        stages.append(variant(f"modes_{mode}", Part.MODES, sirius, VariantData.ROUND_1, mode=mode))
    for frames in a.reaction_frames:
        stages.append(Stage(f"reaction_{frames}", Part.REACTION, Kind.REACTION, (warm,), {"frames": frames}))
    return stages


def build_plan(cfg: StudyConfig) -> list[Stage]:
    """Every stage ``--only`` selects, with the stages they need (which run first if unfinished)."""
    every = method_stages(cfg) + ablation_stages(cfg)
    by_name = {stage.name: stage for stage in every}
    for name in cfg.selected():
        if name not in by_name and name not in list(Part):
            raise SiriusDataError(
                f"--only: '{name}' is neither a part ({', '.join(Part)}) nor a stage of this study"
            )
    wanted = [stage for stage in every if cfg.wants(stage.part, stage.name)]
    needed: set[str] = set()
    todo = [stage.name for stage in wanted]
    while todo:
        name = todo.pop()
        if name not in needed:
            needed.add(name)
            todo.extend(by_name[name].deps)
    return [stage for stage in every if stage.name in needed]
