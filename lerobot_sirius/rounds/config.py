"""Configuration of ``lerobot-sirius rounds`` (a YAML file via ``--config_path``, flags override it)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import ClassVar

from lerobot.configs.policies import PreTrainedConfig
from lerobot.robots.config import RobotConfig

from lerobot_sirius.data.memory import MemoryConfig
from lerobot_sirius.data.weighting import Scheme, WeightingConfig
from lerobot_sirius.envs.configuration_robosuite import RobosuiteEnvConfig, SimEnvConfig
from lerobot_sirius.errors import SiriusDataError, check_choice
from lerobot_sirius.policies.bc_rnn.configuration_bc_rnn import BCRNNConfig
from lerobot_sirius.policy_loading import check_policy_path
from lerobot_sirius.recording.config import FleetConfig
from lerobot_sirius.risk.help import PredictorChoice
from lerobot_sirius.risk.training import RiskConfig
from lerobot_sirius.teleop.config import GatedTeleopConfig
from lerobot_sirius.teleop.simulated import SimulatedOperatorConfig


class Protocol(StrEnum):
    """How deployment and learning alternate; both are the paper's (docs/architecture.md, "Protocols").

    ``rounds``: the protocol of the paper's experiments. Round r is deployed with pi_r until its INTV
    frames reach the target, then pi_(r+1) is trained on the memory. ``parallel``: the paper's
    Algorithm 1. Round r+1 is collected by pi_r while pi_(r+1) trains on the memory after round r.
    """

    ROUNDS = "rounds"
    PARALLEL = "parallel"


class Method(StrEnum):
    """Learning method of the run: Sirius weights, IWR weights, plain BC-RNN (uniform weights), or
    IQL (offline RL on the label rewards, unweighted; with ``--policy.type=iql``)."""

    SIRIUS = "sirius"
    IWR = "iwr"
    BC = "bc"
    IQL = "iql"


METHOD_SCHEMES = {
    Method.SIRIUS: Scheme.SIRIUS,
    Method.IWR: Scheme.IWR,
    Method.BC: Scheme.UNIFORM,
    Method.IQL: Scheme.UNIFORM,
}


@dataclass
class WarmStartConfig:
    """Round 0: M demonstrations by the operator's expert, or an existing demo dataset; and pi_1."""

    num_demos: int = 30
    # Demonstrations recorded elsewhere: a Sirius round dataset is copied, a plain LeRobotDataset
    # (``lerobot-record``) is imported with every frame DEMO (``lerobot-sirius import``).
    dataset: Path | None = None
    # A policy already trained on those demonstrations (a ``pretrained_model`` folder) deployed as pi_1
    # instead of training one; later rounds train the run's ``policy`` config as usual.
    policy: Path | None = None

    def __post_init__(self) -> None:
        if self.policy is not None:
            check_policy_path(self.policy, "--warm_start.policy")


@dataclass
class DeploymentConfig:
    """How long each deployment round runs."""

    # Paper protocol: a round ends after the episode in which its INTV frames reach this share of the
    # demo frames (1/3). Set num_episodes instead for a fixed number of episodes per round.
    intv_fraction: float | None = 1 / 3
    num_episodes: int | None = None
    # Safety cap for the INTV rule (a policy that never needs help would otherwise deploy forever).
    max_episodes: int = 60
    # Episodes the run's recordings (warm-start demos, deployment rounds) attempt at once, in worker
    # processes (simulation only). Attempts keep their seeds and are saved in seed order under the
    # same stopping rule, so a round's data does not depend on this number (docs/architecture.md,
    # "Parallel recording").
    workers: int = 1

    def __post_init__(self) -> None:
        if (self.intv_fraction is None) == (self.num_episodes is None):
            raise SiriusDataError(
                "give exactly one of --deployment.intv_fraction or --deployment.num_episodes"
            )
        if self.max_episodes < 1:
            raise SiriusDataError(f"--deployment.max_episodes={self.max_episodes} must be >= 1")
        if self.workers < 1:
            raise SiriusDataError(f"--deployment.workers={self.workers} must be >= 1")


@dataclass
class RoundsTrainConfig:
    """Training budget of each policy (LeRobot's training loop, see ``lerobot-sirius train``)."""

    steps: int = 2000
    # Training budget in passes over the memory instead of a fixed ``steps``: each policy trains
    # ceil(epochs x memory frames / batch_size) steps, at most ``max_steps``, so that a later, larger
    # memory is not trained less per frame than pi_1's few demos (docs/study.md, "Training budget").
    epochs: float | None = None
    max_steps: int | None = None
    batch_size: int = 16
    num_workers: int = 0
    save_freq: int = 1000
    log_freq: int = 200
    seed: int = 1000
    # Start pi_(k+1) from pi_k's weights (faster rounds). The paper (Algorithm 1) trains every
    # policy from a fresh initialisation, the default.
    init_from_previous: bool = False
    # Steps of the policies started from their predecessor's weights (None: ``steps``).
    finetune_steps: int | None = None
    # Observation features of the policy (``train --inputs``); default: all but the object state
    # when cameras are used.
    inputs: list[str] | None = None
    # Train each policy on several processes: the launcher's command, which gets ``-m lerobot_sirius
    # train --config_path=...`` appended, e.g. '[accelerate,launch,--multi_gpu,--num_processes=4]' or
    # '[torchrun,--standalone,--nproc_per_node=2]'. Unset: train in the rounds process itself.
    launcher: list[str] | None = None

    def __post_init__(self) -> None:
        if self.epochs is not None and self.epochs <= 0:
            raise SiriusDataError(f"--train.epochs={self.epochs} must be above 0")
        if self.max_steps is not None and self.max_steps < 1:
            raise SiriusDataError(f"--train.max_steps={self.max_steps} must be at least 1")

    def estimated_steps(self) -> int:
        """Steps the run-time estimates count per policy: ``max_steps`` for a budget in passes over the
        memory (or ``steps`` without a cap), else ``steps``."""
        return self.max_steps or self.steps if self.epochs else self.steps

    def budget(self, frames: int) -> int:
        """Training steps of a policy whose memory holds ``frames`` frames."""
        if self.epochs is None:
            return self.steps
        steps = math.ceil(self.epochs * frames / self.batch_size)
        return min(steps, self.max_steps) if self.max_steps is not None else steps


class CheckpointChoice(StrEnum):
    """Which checkpoints of each policy are evaluated: the last one, or every saved one."""

    LAST = "last"
    LAST_K = "last_k"
    ALL = "all"


@dataclass
class RoundsEvalConfig:
    """Autonomous success of every policy: seeded trials of the policy alone.

    With ``checkpoints: all`` (the paper's protocol) every saved checkpoint is tried on
    ``selection_episodes`` trials from ``selection_seed``; the ``top_k`` best are then evaluated on
    ``n_episodes`` other trials from ``seed``, which give the reported success (the best checkpoint's,
    and the mean of the top k), and the best one is deployed in the next round. Choosing and reporting
    on the same trials would bias the reported success upwards. With ``last``, only the last
    checkpoint is evaluated, on the ``n_episodes`` report trials. With ``last_k``, the last ``last_k``
    saved checkpoints are evaluated on the same report trials: the reported success is their mean
    (95 % t interval over the trial states), the last checkpoint is deployed (fixed before any trial,
    so nothing is chosen on the report trials), and the policy is flagged still learning when its last
    checkpoint beats the earliest of them on the same trials (paired 95 % interval above 0).
    """

    n_episodes: int = 50
    n_workers: int = 2
    seed: int = 100_000
    checkpoints: str = CheckpointChoice.LAST.value
    selection_episodes: int = 20
    selection_seed: int = 200_000
    top_k: int = 3
    last_k: int = 3

    def __post_init__(self) -> None:
        check_choice(self.checkpoints, list(CheckpointChoice), "--eval.checkpoints")
        for name in ("n_episodes", "n_workers", "selection_episodes", "top_k", "last_k"):
            if getattr(self, name) < 1:
                raise SiriusDataError(f"--eval.{name}={getattr(self, name)} must be at least 1")
        report = range(self.seed, self.seed + self.n_episodes)
        select = range(self.selection_seed, self.selection_seed + self.selection_episodes)
        if self.checkpoints == CheckpointChoice.ALL and set(report) & set(select):
            raise SiriusDataError("--eval.seed and --eval.selection_seed ranges overlap: pick disjoint seeds")

    def evaluated_last(self) -> int | None:
        """How many of a policy's last checkpoints its evaluation reads (None: every one of them)."""
        return {CheckpointChoice.LAST: 1, CheckpointChoice.LAST_K: self.last_k}.get(self.checkpoints)


@dataclass
class DataSourceConfig:
    """``--data.from=DIR``: train and evaluate on another run's round datasets instead of recording.

    ``from`` is a Python keyword, so the field is ``from_dir``; the rounds command accepts both spellings.
    """

    from_dir: Path | None = None


@dataclass
class PaceConfig:
    """Throughputs the banner's run-time estimate assumes (measured on a 2-core CPU, low-dim, cpu preset).

    Only the estimate uses them; change them to match another machine or an image config.
    """

    env_steps_per_s: float = 100.0
    # Training windows per second (steps x batch size): 20 steps/s at batch 16. Counting windows
    # rather than steps keeps the estimate honest when --train.batch_size changes; a larger batch
    # costs a little less per window here (docs/benchmarks.md, "Policy training"), so it errs long.
    train_samples_per_s: float = 320.0
    # Frames of an average episode, as a share of the horizon (deployment and evaluation episodes).
    episode_length_share: float = 0.5

    def train_seconds(self, steps: int, batch_size: int) -> float:
        """Time of ``steps`` training steps of ``batch_size`` windows at this pace."""
        return steps * batch_size / self.train_samples_per_s


@dataclass
class RobotSessionConfig:
    """``--dataset.*`` of a run on a real robot (``--robot.type=...``); simulation takes them from ``env``.

    A real arm has no success signal: the operator ends each episode with the success or failure key,
    and an episode that reaches ``episode_time_s`` unmarked is a failure.
    """

    single_task: str | None = None
    fps: int = 30
    episode_time_s: float = 60.0
    reset_time_s: float = 10.0
    video: bool = True


@dataclass
class RoundsRiskConfig(PredictorChoice):
    """``--risk.*``: help requests in the run's deployments (docs/risk.md). ``path`` is a fixed
    predictor for every round, or for round 1 with ``retrain``; ``threshold`` applies to each round's
    predictor (default: the one each was saved with)."""

    # Refit the predictor on memory r-1 before round r (r >= 2), like the policy; round 1 then deploys
    # with ``path``, or without requests (the operator watching every frame) when there is none.
    retrain: bool = False
    # How the predictor is fitted each round (``risk-train``'s ``--risk.*``).
    train: RiskConfig = field(default_factory=RiskConfig)

    SOURCES: ClassVar[str] = "--risk.path=DIR or --risk.retrain=true"

    @property
    def enabled(self) -> bool:
        return self.path is not None or self.retrain


@dataclass
class RoundsConfig:
    """Warm start plus ``rounds`` rounds of deployment and learning (docs/architecture.md, "Data flow")."""

    output_dir: Path = Path("outputs/rounds/quickstart")
    rounds: int = 3
    method: str = Method.SIRIUS.value
    env: SimEnvConfig = field(default_factory=RobosuiteEnvConfig)
    # A LeRobot robot instead of the simulator (docs/hardware.md): ``env`` is then unused, episodes are
    # timed and judged by the operator, and evaluation is operator-judged trials of the policy alone.
    robot: RobotConfig | None = None
    dataset: RobotSessionConfig = field(default_factory=RobotSessionConfig)
    teleop: GatedTeleopConfig = field(default_factory=SimulatedOperatorConfig)
    policy: PreTrainedConfig = field(default_factory=BCRNNConfig)
    warm_start: WarmStartConfig = field(default_factory=WarmStartConfig)
    deployment: DeploymentConfig = field(default_factory=DeploymentConfig)
    memory: MemoryConfig = field(default_factory=MemoryConfig)
    weighting: WeightingConfig = field(default_factory=WeightingConfig)
    train: RoundsTrainConfig = field(default_factory=RoundsTrainConfig)
    eval: RoundsEvalConfig = field(default_factory=RoundsEvalConfig)
    data: DataSourceConfig = field(default_factory=DataSourceConfig)
    pace: PaceConfig = field(default_factory=PaceConfig)
    risk: RoundsRiskConfig = field(default_factory=RoundsRiskConfig)
    # Deploy each round on a simulated fleet of robots watched by fewer operators (docs/risk.md).
    fleet: FleetConfig = field(default_factory=FleetConfig)
    protocol: str = Protocol.ROUNDS.value
    # Episode k of round r resets the world with seed + 10_000 * r + k.
    seed: int = 0
    # Write a rerun recording of every round's timelines, workload and rollouts.
    rerun: bool = True
    # torch threads per process. Deployment, training and evaluation run side by side; on a small CPU
    # more threads than free cores make every process spin (measured: 0.8 vs 17 steps/s on 2 cores).
    torch_threads: int = 1

    def __post_init__(self) -> None:
        check_choice(self.method, list(Method), "--method")
        check_choice(self.protocol, list(Protocol), "--protocol")
        if self.rounds < 0:
            raise SiriusDataError(f"--rounds={self.rounds} must be >= 0")
        self.weighting.scheme = METHOD_SCHEMES[Method(self.method)].value
        if (Method(self.method) is Method.IQL) != (self.policy.type == Method.IQL.value):
            raise SiriusDataError(
                f"--method={self.method} with --policy.type={self.policy.type}: the iql method and the "
                "iql policy go together"
            )
        if self.robot is not None and not self.dataset.single_task:
            raise SiriusDataError("a run on --robot.type needs --dataset.single_task='...' (the task)")
        if self.fleet.timeline is not None:
            raise SiriusDataError(
                "--fleet.timeline is record's: rounds writes each round's to "
                "RUN/rounds/round_NNN.fleet_timeline.json"
            )
        if self.fleet.horizon_frames is not None:
            raise SiriusDataError(
                "--fleet.horizon_frames is record's: a round ends at its episode count or INTV target"
            )

    @property
    def task_name(self) -> str:
        """What the run is about: the simulated task, or the real robot's task description."""
        if self.robot is None:
            return self.env.task
        return f"{self.robot.type} ({self.dataset.single_task})"

    def episode_frames(self) -> int:
        """Frames of a full-length episode (the simulated horizon, or episode_time_s at fps)."""
        if self.robot is None:
            return int(self.env.episode_length or 0)
        return round(self.dataset.episode_time_s * self.dataset.fps)

    def estimated_minutes(self) -> float:
        """Rough run time: demos, deployment and evaluation episodes, training steps
        (``train.estimated_steps``), all at ``pace``."""
        steps = self.train.estimated_steps()
        horizon = self.episode_frames() * self.pace.episode_length_share
        deployed = self.deployment.num_episodes or self.deployment.max_episodes / 2
        recorded = 0 if self.data.from_dir else self.warm_start.num_demos + self.rounds * deployed
        workers = max(1, self.eval.n_workers) if self.robot is None else 1
        evaluated = (self.rounds + 1) * self.eval_trials_per_policy(steps) / workers
        steps_per_s = self.pace.env_steps_per_s if self.robot is None else self.dataset.fps
        env_s = (recorded + evaluated) * horizon / steps_per_s
        train_s = (self.rounds + 1) * self.pace.train_seconds(steps, self.train.batch_size)
        return (env_s + train_s) / 60.0

    def eval_trials_per_policy(self, steps: int) -> int:
        """Evaluation episodes of one policy trained ``steps`` steps, under ``eval.checkpoints``."""
        choice = CheckpointChoice(self.eval.checkpoints)
        if choice is CheckpointChoice.LAST:
            return self.eval.n_episodes
        if choice is CheckpointChoice.LAST_K:
            return self.eval.last_k * self.eval.n_episodes
        saved = max(1, math.ceil(steps / self.train.save_freq))
        return saved * self.eval.selection_episodes + min(saved, self.eval.top_k) * self.eval.n_episodes

    @property
    def source_dir(self) -> Path | None:
        """Output folder of the run whose round datasets this run reuses (``--data.from``)."""
        return self.data.from_dir
