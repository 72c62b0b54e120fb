"""Leader-arm takeover: a LeRobot leader arm (SO-100/SO-101, Koch, OMX, OpenArm) as a gated operator.

``--teleop.type=so101_leader`` (and the other leaders below) takes LeRobot's own leader settings
(``--teleop.port``, ``--teleop.id``, ``--teleop.calibration_dir``, ...) plus the takeover settings of
:class:`LeaderTakeoverConfig`. While the policy acts, the person watches with the leader at rest. They
take over with ``take_key`` (a USB foot pedal that types a key works the same way), or, with
``motion_threshold`` set, by moving the leader that far from where it rested when the policy got
control. From then on the follower follows the leader and the frames are INTV; ``take_key`` again
hands back. At every takeover, and at the start of a demonstration, the follower is brought to the
leader's pose by the handover ramp (:mod:`lerobot_sirius.teleop.handover`); those frames are flagged
``handover``. Keys come from ``--teleop.switch``, a LeRobot teleoperator whose ``get_action`` names
the keys held down (LeRobot's ``keyboard`` by default).

Motion is measured from the leader's own rest pose, not from the follower's pose: while the policy
acts the follower moves away from a leader that nobody touches, so that distance says nothing about
the person.
"""

from __future__ import annotations

import dataclasses
import importlib
import logging
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from lerobot.teleoperators.config import TeleoperatorConfig
from lerobot.teleoperators.keyboard import KeyboardTeleopConfig
from lerobot.teleoperators.teleoperator import Teleoperator
from lerobot.teleoperators.utils import make_teleoperator_from_config
from lerobot.utils.constants import OBS_STATE

from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.teleop.config import GatedTeleopConfig
from lerobot_sirius.teleop.gated import EpisodeEvent, GatedTeleoperator, OperatorCommand
from lerobot_sirius.teleop.handover import HandoverRamp

# LeRobot 0.4.4's single-arm leaders, by their ``--teleop.type`` name, and the modules defining them
# (importing a config module imports no motor SDK; the SDKs load when a bus is built).
LEADER_TYPES: tuple[str, ...] = (
    "so100_leader", "so101_leader", "koch_leader", "omx_leader", "openarm_leader",
)  # fmt: skip
LEADER_MODULES: tuple[str, ...] = (
    "lerobot.teleoperators.so_leader",
    "lerobot.teleoperators.koch_leader",
    "lerobot.teleoperators.omx_leader",
    "lerobot.teleoperators.openarm_leader",
)


@dataclass(kw_only=True)
class LeaderTakeoverConfig(GatedTeleopConfig):
    """Takeover settings shared by every gated leader arm (see the module docstring).

    Args:
        switch: the LeRobot teleoperator that reports held keys (``--teleop.switch.type=keyboard``).
        take_key: take over, and hand back (a pedal that types this key works too).
        success_key / failure_key: end the episode and mark it (real arms have no success signal).
        estop_key: emergency stop: torque off, the episode in progress dropped, the session ended.
        motion_threshold: also take over when any leader joint moves this far from its rest pose
            (joint units, degrees for the SO arms); None: by key only.
        ramp_step: the handover ramp's largest joint change per frame (joint units).
    """

    # Which LeRobot leader config class the gated one extends (set per generated subclass).
    leader_class: ClassVar[type[TeleoperatorConfig]]
    # Frames carry the ``handover`` column (the record loop adds it to the dataset's features).
    records_handover: ClassVar[bool] = True

    switch: TeleoperatorConfig = field(default_factory=KeyboardTeleopConfig)
    take_key: str = "t"
    success_key: str = "y"
    failure_key: str = "n"
    estop_key: str = "x"
    motion_threshold: float | None = None
    ramp_step: float = 2.0

    @classmethod
    def device_class(cls) -> type[GatedTeleoperator]:
        return LeaderArmTeleop

    def leader_config(self) -> TeleoperatorConfig:
        """LeRobot's own config of the leader, from the fields it defines."""
        names = [f.name for f in dataclasses.fields(self.leader_class) if f.init]
        return self.leader_class(**{name: getattr(self, name) for name in names})


def register_gated_leader(name: str) -> type[LeaderTakeoverConfig]:
    """Register ``--teleop.type=<name>`` for the LeRobot leader registered under ``name``."""
    base = TeleoperatorConfig.get_choice_class(name)
    camel = "".join(part.capitalize() for part in name.split("_"))
    cls = dataclass(kw_only=True)(
        type(f"Gated{camel}Config", (LeaderTakeoverConfig, base), {"__module__": __name__})
    )
    cls.leader_class = base
    cls.__doc__ = f"``--teleop.type={name}``: LeRobot's {name} settings plus the takeover settings."
    GatedTeleopConfig.register_subclass(name)(cls)
    return cls


class LeaderArmTeleop(GatedTeleoperator):
    """A leader arm that the person takes over with; see the module docstring."""

    config_class = LeaderTakeoverConfig
    name = "leader_arm"

    def __init__(self, config: LeaderTakeoverConfig):
        super().__init__(config)
        self.config = config
        self.leader: Teleoperator = make_teleoperator_from_config(config.leader_config())
        self.switch: Teleoperator = make_teleoperator_from_config(config.switch)
        self.ramp = HandoverRamp(config.ramp_step)
        self._state_index: np.ndarray | None = None
        self._held: set[str] = set()
        self._events: set[EpisodeEvent] = set()
        self._active = False
        self._rest: np.ndarray | None = None

    @property
    def action_features(self) -> dict:
        return dict(self.leader.action_features)

    @property
    def joint_names(self) -> list[str]:
        return list(self.leader.action_features)

    @property
    def is_connected(self) -> bool:
        return self.leader.is_connected

    def observe_features(self, features: dict[str, dict]) -> None:
        """Find the follower's joint positions in ``observation.state`` (the ramp starts from them)."""
        names = list(features.get(OBS_STATE, {}).get("names") or [])
        missing = [n for n in self.joint_names if n not in names]
        if missing:
            raise SiriusDataError(
                f"--teleop.type={self.config.type}: the robot's {OBS_STATE} lacks {missing}; the leader "
                "needs a follower that reports the same joint positions it commands"
            )
        self._state_index = np.array([names.index(n) for n in self.joint_names])

    def connect(self, calibrate: bool = True) -> None:
        self.leader.connect(calibrate)
        self.switch.connect()
        if self.switch.is_connected:
            return
        where = f"--teleop.switch.type={self.config.switch.type} reads no keys (no display: is DISPLAY set?)"
        if self.config.motion_threshold is None:
            raise SiriusDataError(f"{where}; set --teleop.motion_threshold to take over by moving the leader")
        logging.warning("%s: taking over by moving the leader only", where)

    def disconnect(self) -> None:
        for device in (self.switch, self.leader):
            if device.is_connected:
                device.disconnect()

    def get_action(self) -> dict[str, Any]:
        return self.leader.get_action()

    def reset_episode(self, seed: int | None = None) -> None:
        self._active = False
        self._rest = None
        self._events.clear()
        self.ramp.done = True

    def _pressed(self) -> set[str]:
        """Keys pressed since the last frame (press edges of the held keys)."""
        if not self.switch.is_connected:
            return set()
        held = {str(k) for k in self.switch.get_action()}
        pressed, self._held = held - self._held, held
        return pressed

    def _follower_pose(self, observation: dict) -> np.ndarray:
        if self._state_index is None:
            raise SiriusDataError(f"--teleop.type={self.config.type}: call observe_features() before gate()")
        return np.asarray(observation[OBS_STATE], dtype=np.float32)[self._state_index]

    def _moved(self, pose: np.ndarray) -> bool:
        limit, rest = self.config.motion_threshold, self._rest
        return limit is not None and rest is not None and bool(np.any(np.abs(pose - rest) > limit))

    def gate(self, observation: dict, robot_action: np.ndarray | None) -> OperatorCommand:
        cfg = self.config
        pressed = self._pressed()
        for key, event in ((cfg.success_key, EpisodeEvent.SUCCESS), (cfg.failure_key, EpisodeEvent.FAILURE),
                           (cfg.estop_key, EpisodeEvent.ESTOP)):  # fmt: skip
            if key in pressed:
                self._events.add(event)
        leader = self.leader.get_action()
        pose = np.array([leader[n] for n in self.joint_names], dtype=np.float32)
        if self._rest is None:
            self._rest = pose
        if robot_action is None:  # a demonstration: the person drives from the first frame
            active = True
        elif self._active:
            active = cfg.take_key not in pressed
        else:
            active = cfg.take_key in pressed or self._moved(pose)
        if active and not self._active:
            self.ramp.start(self._follower_pose(observation))
        if self._active and not active:
            self._rest = pose
        self._active = active
        if not active:
            return OperatorCommand(active=False)
        command, ramping = self.ramp.step(pose)
        return OperatorCommand(active=True, action=command.copy(), handover=ramping)

    def episode_events(self) -> set[EpisodeEvent]:
        events, self._events = self._events, set()
        return events

    @property
    def wants_session_keys(self) -> bool:
        return isinstance(self.config.switch, KeyboardTeleopConfig)

    def reserved_keys(self) -> set[str]:
        cfg = self.config
        return {cfg.take_key, cfg.success_key, cfg.failure_key, cfg.estop_key}

    def bindings(self) -> dict[str, str]:
        cfg = self.config
        moved = "" if cfg.motion_threshold is None else f" (or move the leader by {cfg.motion_threshold:g})"
        return {
            cfg.take_key: f"take over{moved} / hand back",
            cfg.success_key: "end the episode: success",
            cfg.failure_key: "end the episode: failure",
            cfg.estop_key: "emergency stop: torque off, session ends",
        }


for _module in LEADER_MODULES:
    importlib.import_module(_module)
for _name in LEADER_TYPES:
    register_gated_leader(_name)
