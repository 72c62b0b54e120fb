"""Configuration of ``lerobot-sirius study`` (docs/study.md): a base rounds run, seeds, methods, ablations.

Every run of the study is the ``base`` rounds config with a few fields changed (seed, method, data
source, weighting, operator), so a study is read like the ``rounds`` config it varies.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path

from lerobot.configs.policies import PreTrainedConfig

from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.data.memory import Strategy
from lerobot_sirius.data.weighting import Mode
from lerobot_sirius.errors import SiriusDataError, check_choice
from lerobot_sirius.policies.iql.configuration_iql import IQLConfig
from lerobot_sirius.ray_session import RayConfig
from lerobot_sirius.rounds.config import Method, RoundsConfig
from lerobot_sirius.rounds.sessions import check_sessions


class Launcher(StrEnum):
    """What runs the stages: processes on this machine, or tasks on a Ray cluster (docs/study.md)."""

    LOCAL = "local"
    RAY = "ray"


class Part(StrEnum):
    """What ``--only`` selects: the comparison of methods or an ablation (``--only=p_intv,modes``: both)."""

    METHODS = "methods"
    MEMORY = "memory"
    P_INTV = "p_intv"
    CLASSES = "classes"
    MODES = "modes"
    REACTION = "reaction"


@dataclass
class SeedOffsets:
    """How study seed ``s`` shifts the base run's seeds, so that seeds never share a world state.

    Deployment episode k of round r of seed s resets with ``base.seed + s * run + 10_000 * r + k``;
    its evaluation trials start at ``base.eval.seed + s * eval`` (the same states for every method
    of that seed: paired evaluation); training seeds shift by ``s * train``.
    """

    run: int = 1_000_000
    eval: int = 1_000
    train: int = 100


@dataclass
class MemoryAblationConfig:
    """LFI, MFI, FIFO, FILO and Uniform at each capacity, against keeping everything (Base).

    A capacity is the share of the deployment episodes kept; the demonstrations are always kept.
    """

    strategies: list[str] = field(
        default_factory=lambda: [s.value for s in Strategy if s is not Strategy.NONE]
    )
    capacities: list[float] = field(default_factory=lambda: [0.15, 0.30])

    def __post_init__(self) -> None:
        for name in self.strategies:
            check_choice(
                name, [s.value for s in Strategy if s is not Strategy.NONE], "--ablations.memory.strategies"
            )
        for share in self.capacities:
            if not 0.0 < share < 1.0:
                raise SiriusDataError(f"--ablations.memory.capacities: {share} must lie in (0, 1)")


@dataclass
class AblationsConfig:
    """The ablations, all on one seed's Sirius run (docs/study.md, "Stages")."""

    # Which study seed's Sirius run the ablations use.
    seed: int = 0
    # Evaluation trials of every variant (report trials of that seed, so the variants are paired with
    # the Sirius policies of the seed).
    n_episodes: int = 30
    # Checkpoint spacing of the variants; the memory variants evaluate every one (convergence).
    save_freq: int = 1000
    memory: MemoryAblationConfig = field(default_factory=MemoryAblationConfig)
    # P*(intv) from the data's INTV share up to the share that leaves ROBOT nothing, in this many steps.
    p_intv_steps: int = 5
    # Classes removed in turn (counted as ROBOT) on round-1 data.
    classes: list[str] = field(default_factory=lambda: ["demo", "intv", "preintv"])
    modes: list[str] = field(default_factory=lambda: [m.value for m in Mode])
    # The simulated operator's reaction delay (frames), each with the PREINTV window below.
    reaction_frames: list[int] = field(default_factory=lambda: [5, 15, 40])
    reaction_preintv_frames: int = 15
    # Deployment rounds of each reaction-delay run.
    reaction_rounds: int = 1

    def __post_init__(self) -> None:
        for name in self.classes:
            check_choice(
                name, [c.label for c in DataClass if c is not DataClass.ROBOT], "--ablations.classes"
            )
        for name in self.modes:
            check_choice(name, [m.value for m in Mode], "--ablations.modes")
        if self.p_intv_steps < 2:
            raise SiriusDataError(f"--ablations.p_intv_steps={self.p_intv_steps} must be at least 2")
        if any(f < 1 for f in self.reaction_frames) or self.reaction_rounds < 1:
            raise SiriusDataError("--ablations.reaction_frames and reaction_rounds must be at least 1")


@dataclass
class PilotConfig:
    """What the design's sensitivity is computed from, stated before the study runs.

    ``success``: the expected autonomous success (a pilot's); ``seed_sd``: the standard deviation of a
    method's success between seeds; ``power``: of the detectable difference.
    """

    success: float = 0.25
    seed_sd: float = 0.06
    power: float = 0.8


@dataclass
class StudyRayConfig(RayConfig):
    """``--ray.*`` of the study: where the cluster is, and the GPUs a stage that trains asks for."""

    # GPUs each stage asks Ray for (0: one when the policy's device is CUDA on the driver). A stage
    # given a GPU trains on it, whatever device the driver resolved: LeRobot turns ``device: cuda``
    # into ``cpu`` when the config is parsed on a machine without CUDA, such as a cluster's head node.
    train_gpus: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.train_gpus < 0:
            raise SiriusDataError(f"--ray.train_gpus={self.train_gpus} must be >= 0")


@dataclass
class StudyConfig:
    """``lerobot-sirius study --config_path=configs/study_cpu.yaml``."""

    output_dir: Path = Path("outputs/study/study_cpu")
    base: RoundsConfig = field(default_factory=RoundsConfig)
    seeds: list[int] = field(default_factory=lambda: [0, 1, 2])
    methods: list[str] = field(default_factory=lambda: [m.value for m in Method])
    # The policy of the IQL method (the other methods train ``base.policy``).
    iql_policy: PreTrainedConfig = field(default_factory=IQLConfig)
    seed_offsets: SeedOffsets = field(default_factory=SeedOffsets)
    ablations: AblationsConfig = field(default_factory=AblationsConfig)
    pilot: PilotConfig = field(default_factory=PilotConfig)
    # ``local``: stages in processes on this machine, ``jobs`` at a time; ``ray``: Ray tasks, placed by
    # the CPUs and GPU each asks for (``ray`` says where the cluster is).
    launcher: str = Launcher.LOCAL.value
    ray: StudyRayConfig = field(default_factory=StudyRayConfig)
    # Stages run at once by the local launcher, each in its own process (one core each with
    # ``base.torch_threads: 1``).
    jobs: int = 2
    # Run only these parts or stages (comma-separated, e.g. 'p_intv,modes' or 'iwr_seed_1') and the
    # stages they need.
    only: str | None = None
    # List the stages and what they would run, run nothing.
    dry_run: bool = False
    # Write the report from what has finished so far (no lock: works next to a running study).
    report_only: bool = False
    # Results archive of earlier sittings (study/archive.py): its stages count as finished, and this
    # sitting's finished stages are added to it. None: the output folder alone.
    archive: Path | None = None
    # Where the snapshots of unfinished stages go (study/partial.py), outside the archive so that an
    # archive kept in a repository never commits them; the archive records the place. None:
    # ``$XDG_CACHE_HOME`` (default ~/.cache) ``/lerobot-sirius/partial/<config sha256, 16 digits>``.
    partial_store: Path | None = None
    # Where the stages meet when their nodes share no disk (study/storage.py): a directory, an fsspec
    # URL (file://, s3://, gs://) or hf://datasets/USER/NAME. Each stage fetches the folders it needs
    # from it and puts its own there; the driver fetches every ended stage. None: the output folder,
    # which every node must then see at the same path.
    storage: str | None = None

    def __post_init__(self) -> None:
        for name in self.methods:
            check_choice(name, list(Method), "--methods")
        if Method.SIRIUS.value not in self.methods:
            raise SiriusDataError(
                "--methods must include sirius: the other methods and the ablations use its runs"
            )
        if not self.seeds or len(set(self.seeds)) != len(self.seeds) or min(self.seeds) < 0:
            raise SiriusDataError(f"--seeds={self.seeds}: give distinct non-negative seeds")
        if self.ablations.seed not in self.seeds:
            raise SiriusDataError(
                f"--ablations.seed={self.ablations.seed} is not one of --seeds={self.seeds}"
            )
        check_choice(self.launcher, list(Launcher), "--launcher")
        if self.jobs < 1:
            raise SiriusDataError(f"--jobs={self.jobs} must be at least 1")
        if self.iql_policy.type != Method.IQL.value:
            raise SiriusDataError(f"--iql_policy.type={self.iql_policy.type}: the IQL method needs type iql")
        if self.base.robot is not None or self.base.data.from_dir is not None:
            raise SiriusDataError("--base: a study runs in simulation and records its own rounds")
        if self.base.rounds < 1:
            raise SiriusDataError(f"--base.rounds={self.base.rounds}: a study needs at least one round")
        try:
            check_sessions(self.base)
        except SiriusDataError as error:
            raise SiriusDataError(f"--base: {error}") from None

    def wants(self, part: Part, stage: str) -> bool:
        """Whether ``--only`` names this stage or its part."""
        return self.only is None or part.value in self.selected() or stage in self.selected()

    def selected(self) -> list[str]:
        """The parts and stages ``--only`` names (none: everything)."""
        return [] if self.only is None else [p.strip() for p in self.only.split(",")]
