"""A simulated human operator: a scripted expert that watches the robot and takes over when needed.

It stands in for a person behind a SpaceMouse wherever the record loop expects a
``GatedTeleoperator``. Each step it compares the robot's proposed action with what its expert would
do and watches the task's progress. *Trouble* is any of: the robot's action departs from the
expert's by more than ``divergence_threshold`` during a critical phase (grasp, insertion); no
progress for ``no_progress_frames`` frames; the held object was dropped. Like a person, it reacts
late: it takes over only once trouble has persisted for ``reaction_frames`` frames (the delay that
PREINTV labels model), then drives with the expert until the task reaches the next milestone past
the bottleneck it took over at, and hands back. With no robot action (demonstrations) it always
acts. Given the same seed, it makes the same decisions.

The operator reads privileged simulator state, so it needs the environment: call ``attach(env)``
before the first ``gate``; the observation passed to ``gate`` is not used.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from lerobot.teleoperators.config import TeleoperatorConfig

from lerobot_sirius.action_space import ACTION_NAMES
from lerobot_sirius.envs.robosuite_env import RobosuiteEnv
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.experts import ExpertStyleConfig, make_expert
from lerobot_sirius.teleop.gated import GatedTeleoperator, OperatorCommand


@TeleoperatorConfig.register_subclass("simulated")
@dataclass(kw_only=True)
class SimulatedOperatorConfig(TeleoperatorConfig):
    """Thresholds of the simulated operator (frames are control steps, 20 per second)."""

    task: str = "NutAssemblySquare"
    seed: int = 0
    reaction_frames: int = 15
    divergence_threshold: float = 0.6  # L2 norm between robot and expert 7-D actions
    no_progress_frames: int = 20
    progress_epsilon: float = 0.01  # smallest rise of the expert's progress score that counts
    style: ExpertStyleConfig = field(default_factory=ExpertStyleConfig)


@dataclass
class _Watch:
    """Per-episode bookkeeping of the operator."""

    frame: int = 0
    active: bool = False
    trouble_since: int | None = None
    best_progress: float = -np.inf
    improved_at: int = 0
    peak_stage: int = 0
    handback_stage: int = 0
    takeovers: list[int] = field(default_factory=list)
    handbacks: list[int] = field(default_factory=list)


class SimulatedOperator(GatedTeleoperator):
    """Scripted-expert operator with human-like gating; see the module docstring."""

    config_class = SimulatedOperatorConfig
    name = "simulated"

    def __init__(self, config: SimulatedOperatorConfig):
        super().__init__(config)
        self.config = config
        self.expert = make_expert(config.task, seed=config.seed)
        self.expert.config.style = config.style
        self.env: RobosuiteEnv | None = None
        self.watch = _Watch()
        self.reason: str | None = None
        self._last_action = np.zeros(len(ACTION_NAMES), dtype=np.float32)

    def attach(self, env: RobosuiteEnv) -> None:
        """Give the operator the environment whose privileged state it watches."""
        self.env = env.unwrapped

    @property
    def is_connected(self) -> bool:
        return self.env is not None

    def connect(self, calibrate: bool = True) -> None:
        if self.env is None:
            raise SiriusDataError("--teleop.type=simulated: attach(env) must be called before connect()")

    def get_action(self) -> dict[str, float]:
        return dict(zip(ACTION_NAMES, self._last_action.tolist(), strict=True))

    def disconnect(self) -> None:
        self.env = None

    def reset_episode(self, seed: int | None = None) -> None:
        self.expert.reset(seed)
        self.watch = _Watch()
        self.reason = None

    def gate(self, observation: dict, robot_action: np.ndarray | None) -> OperatorCommand:
        if self.env is None:
            raise SiriusDataError("--teleop.type=simulated: call attach(env) before gate()")
        expert_action = self.expert.act(self.env)
        self._last_action = expert_action
        if robot_action is None:
            return OperatorCommand(active=True, action=expert_action)
        watch = self.watch
        stage = self.expert.stage(self.env)
        self._track_progress(stage)
        if watch.active:
            self._maybe_hand_back(stage)
        else:
            proposal = np.asarray(robot_action, dtype=np.float32).reshape(-1)
            self._maybe_take_over(stage, proposal, expert_action)
        watch.frame += 1
        return OperatorCommand(active=watch.active, action=expert_action if watch.active else None)

    def _track_progress(self, stage: int) -> None:
        watch = self.watch
        progress = self.expert.progress(self.env)
        if progress > watch.best_progress + self.config.progress_epsilon:
            watch.best_progress, watch.improved_at = progress, watch.frame
        watch.peak_stage = max(watch.peak_stage, stage)

    def trouble(self, stage: int, robot_action: np.ndarray, expert_action: np.ndarray) -> str | None:
        """Why the robot is in trouble at this frame, or None."""
        watch = self.watch
        if watch.peak_stage > 0 and stage == 0:
            return "dropped"
        if watch.frame - watch.improved_at >= self.config.no_progress_frames:
            return "no_progress"
        critical = self.expert.phase in self.expert.critical_phases
        if critical and np.linalg.norm(robot_action - expert_action) > self.config.divergence_threshold:
            return "divergence"
        return None

    def _maybe_take_over(self, stage: int, robot_action: np.ndarray, expert_action: np.ndarray) -> None:
        watch = self.watch
        reason = self.trouble(stage, robot_action, expert_action)
        if reason is None:
            watch.trouble_since = None
            return
        if watch.trouble_since is None:
            watch.trouble_since, self.reason = watch.frame, reason
        if watch.frame - watch.trouble_since >= self.config.reaction_frames:
            watch.active = True
            watch.takeovers.append(watch.frame)
            later = [m for m in self.expert.milestones if m > stage]
            watch.handback_stage = later[0] if later else len(self.expert.stages) - 1

    def _maybe_hand_back(self, stage: int) -> None:
        watch = self.watch
        if stage >= watch.handback_stage and self.expert.phase not in self.expert.critical_phases:
            watch.active = False
            watch.trouble_since = None
            watch.handbacks.append(watch.frame)
            watch.improved_at = watch.frame
            watch.peak_stage = stage
