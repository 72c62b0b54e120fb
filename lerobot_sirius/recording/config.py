"""Configuration of ``lerobot-sirius record`` (draccus dataclasses, LeRobot-style flag names)."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path

from lerobot.envs.configs import EnvConfig
from lerobot.robots.config import RobotConfig

from lerobot_sirius.data.round_dataset import DEFAULT_PREINTV_FRAMES
from lerobot_sirius.errors import SiriusDataError, check_choice
from lerobot_sirius.references import PolicyRef, resolve_root
from lerobot_sirius.risk.help import HelpConfig
from lerobot_sirius.teleop.config import GatedTeleopConfig, waits_for_requests
from lerobot_sirius.teleop.kinematics import KinematicsConfig

SIMULATED_TELEOP = "simulated"


@dataclass
class RecordDatasetConfig:
    """``--dataset.*``: where and how the round dataset is written."""

    repo_id: str = "local/sirius_round"
    # Defaults to LeRobot's cache folder for repo_id.
    root: Path | None = None
    num_episodes: int = 10
    # Deployment round of every frame; 0 (demonstrations) without a policy, 1 by default with one.
    round: int | None = None
    fps: int = 20
    video: bool = True
    # Task description stored with every frame; defaults to the simulated task's description.
    single_task: str | None = None
    preintv_frames: int = DEFAULT_PREINTV_FRAMES
    # Real robots only (simulated ones have a horizon and reset themselves).
    episode_time_s: float = 60.0
    reset_time_s: float = 10.0
    image_writer_threads: int = 4
    # Save episodes that end without success; false drops them (the paper trains on successful team
    # episodes only) and counts them in the summary's ``dropped_failed``.
    keep_failed: bool = True
    # With keep_failed=false: save the dropped attempts in this dataset of their own instead of
    # throwing them away, so that the risk predictor can learn from failures nobody stepped into.
    dropped_root: Path | None = None

    def __post_init__(self) -> None:
        if self.dropped_root is not None and self.keep_failed:
            raise SiriusDataError(
                "--dataset.dropped_root keeps the attempts --dataset.keep_failed=false drops; with "
                "keep_failed=true nothing is dropped"
            )
        if (
            self.dropped_root is not None
            and self.root is not None
            and Path(self.dropped_root) == Path(self.root)
        ):
            raise SiriusDataError(
                f"--dataset.dropped_root={self.dropped_root} must differ from --dataset.root"
            )

    def resolve_root(self) -> Path:
        return resolve_root(self.root, self.repo_id)


@dataclass
class StopConfig:
    """``--stop.*``: stop after the episode in which the round's INTV frames reach ``intv_frames``."""

    intv_frames: int | None = None


@dataclass
class EpisodeEndConfig:
    """``--episode.*``: when a simulated episode ends by itself."""

    # Consecutive steps the task must stay solved before the episode ends as a success.
    success_hold_frames: int = 5


@dataclass
class DisplayConfig:
    """``--display.*``: headless live view, written to a rerun ``.rrd`` file."""

    save: Path | None = None


class Allocator(StrEnum):
    """Which waiting robot a free operator goes to: the riskiest, the one that has waited longest, one
    drawn at random (seeded by ``--seed``), or, for the oracle, the robot the simulated operator's own
    judgement finds in trouble longest (every robot judged on every frame; no predictor asked)."""

    RISK = "risk"
    FIFO = "fifo"
    RANDOM = "random"
    ORACLE = "oracle"


@dataclass
class FleetConfig:
    """``--fleet.*``: several simulated robots side by side, watched by fewer operators who come when a
    robot asks for help (recording/fleet.py; docs/risk.md, "A fleet")."""

    robots: int = 1
    operators: int = 1
    # Write each frame's state of every robot (alone, waiting, watched, driven) to this JSON file.
    timeline: Path | None = None
    allocator: str = Allocator.RISK.value
    # Hard resets: a robot whose attempt failed needs an operator for this many frames before its next
    # attempt (0: it resets itself, as a simulated reset takes no time).
    reset_frames: int = 0
    # Pre-emption: an operator who has had a robot for at least this many frames goes to a riskier
    # robot that waits (None: an operator stays until its robot no longer wants one).
    min_intervention_frames: int | None = None
    # A robot that waits for an operator keeps the operator-side judgement running on its frames (its
    # trouble timers), so the operator who comes knows how long it has been in trouble; false: a
    # waiting robot is unseen, and judging starts afresh when an operator comes.
    judge_waiting: bool = False
    # Run for this many frames of the fleet's clock (Fleet-DAgger's fixed time), unless
    # --dataset.num_episodes are saved first; attempts still running then are not counted.
    horizon_frames: int | None = None

    def __post_init__(self) -> None:
        if self.robots < 1:
            raise SiriusDataError(f"--fleet.robots={self.robots} must be at least 1")
        check_choice(self.allocator, list(Allocator), "--fleet.allocator")
        if self.reset_frames < 0:
            raise SiriusDataError(f"--fleet.reset_frames={self.reset_frames} must be >= 0")
        if self.min_intervention_frames is not None and self.allocator != Allocator.RISK:
            raise SiriusDataError(
                "--fleet.min_intervention_frames pre-empts for a riskier robot: use --fleet.allocator=risk"
            )
        if self.min_intervention_frames is not None and self.min_intervention_frames < 1:
            raise SiriusDataError(
                f"--fleet.min_intervention_frames={self.min_intervention_frames} must be at least 1"
            )
        if self.horizon_frames is not None and self.horizon_frames < 1:
            raise SiriusDataError(f"--fleet.horizon_frames={self.horizon_frames} must be at least 1")
        if not 1 <= self.operators <= self.robots:
            raise SiriusDataError(
                f"--fleet.operators={self.operators} must be between 1 and --fleet.robots={self.robots}"
            )

    @property
    def enabled(self) -> bool:
        return self.robots > 1


@dataclass
class RecordConfig:
    """Demonstrations (no policy) or gated deployment (``--policy.path``) into one round dataset."""

    env: EnvConfig | None = None
    robot: RobotConfig | None = None
    teleop: GatedTeleopConfig | None = None
    policy: PolicyRef = field(default_factory=PolicyRef)
    dataset: RecordDatasetConfig = field(default_factory=RecordDatasetConfig)
    stop: StopConfig = field(default_factory=StopConfig)
    episode: EpisodeEndConfig = field(default_factory=EpisodeEndConfig)
    display: DisplayConfig = field(default_factory=DisplayConfig)
    # An end-effector device (SpaceMouse, keyboard, gamepad) on a joint-space arm (docs/hardware.md).
    kinematics: KinematicsConfig = field(default_factory=KinematicsConfig)
    # Help requests from a risk predictor (``lerobot-sirius risk-train``; docs/risk.md).
    risk: HelpConfig = field(default_factory=HelpConfig)
    # Spawn a rerun viewer showing cameras, state, action, class and interventions live.
    display_data: bool = False
    # Append to the existing dataset at --dataset.root (without it, an existing dataset is refused).
    resume: bool = False
    # Episode k of the dataset resets the world with seed + k.
    seed: int = 0
    # Pace the loop at the dataset fps; default: yes, unless the operator is simulated.
    realtime: bool | None = None
    # Append one JSON line per finished episode attempt (seed, saved, success, frames, interventions,
    # the operator's trace) to this file; a resumed session continues its seeds from it.
    outcomes_log: Path | None = None
    # Evaluation trials on a real robot: the policy acts alone and the operator only judges (success or
    # failure keys); a takeover still works, for safety, and ends the trial as a failure.
    judge_only: bool = False
    # Attempts run at once in worker processes (simulation with the simulated operator only). Attempt a
    # is seeded seed + a in whichever worker runs it, and attempts are saved in seed order with the
    # rules of a one-worker session, so the dataset and --outcomes_log do not depend on this number.
    workers: int = 1
    fleet: FleetConfig = field(default_factory=FleetConfig)

    def __post_init__(self) -> None:
        if (self.env is None) == (self.robot is None):
            raise SiriusDataError("give exactly one of --env.type=... (simulation) or --robot.type=...")
        if self.teleop is None:
            raise SiriusDataError("give --teleop.type=spacemouse|keyboard|gamepad|simulated")
        if self.dataset.round is None:
            self.dataset.round = 0 if self.policy.path is None else 1
        if self.policy.path is None and self.dataset.round != 0:
            raise SiriusDataError(
                f"--dataset.round={self.dataset.round}: demonstrations (no --policy.path) are round 0"
            )
        if self.policy.path is not None and self.dataset.round < 1:
            raise SiriusDataError("--dataset.round must be >= 1 for a deployment (--policy.path given)")
        if self.dataset.num_episodes < 1:
            raise SiriusDataError(f"--dataset.num_episodes={self.dataset.num_episodes} must be at least 1")
        if self.risk.enabled and self.policy.path is None:
            raise SiriusDataError("--risk.path needs a deployment (--policy.path): a policy asks for help")
        if waits_for_requests(self.teleop) and not self.risk.enabled:
            raise SiriusDataError("--teleop.attention=on_request needs --risk.path=DIR (who would call it?)")
        if self.judge_only and self.policy.path is None:
            raise SiriusDataError("--judge_only=true needs a policy to judge (--policy.path)")
        if self.workers < 1:
            raise SiriusDataError(f"--workers={self.workers} must be at least 1")
        if self.workers > 1 and (self.env is None or self.teleop.type != SIMULATED_TELEOP):
            raise SiriusDataError("--workers > 1 needs --env.type (simulation) and --teleop.type=simulated")
        if self.workers > 1 and (self.display_data or self.display.save is not None):
            raise SiriusDataError("--display_data / --display.save show one session: use --workers=1")
        if self.fleet.enabled:
            self.check_fleet()

    def check_fleet(self) -> None:
        """A fleet is simulated robots whose simulated operators come when the predictor calls them."""
        if self.env is None or self.teleop.type != SIMULATED_TELEOP:
            raise SiriusDataError(
                "--fleet.robots > 1 needs --env.type (simulation) and --teleop.type=simulated"
            )
        if not self.risk.enabled or not waits_for_requests(self.teleop):
            raise SiriusDataError(
                "--fleet.robots > 1 needs --risk.path=DIR and --teleop.attention=on_request (operators come "
                "when a robot asks for help)"
            )
        if self.workers > 1:
            raise SiriusDataError("--fleet.robots > 1 steps its robots in one process: use --workers=1")
        if self.display_data or self.display.save is not None:
            raise SiriusDataError("--display_data / --display.save show one session: a fleet has several")

    @property
    def deployment(self) -> bool:
        return self.policy.path is not None
