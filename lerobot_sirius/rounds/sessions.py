"""The ``lerobot-sirius record`` sessions a rounds run is made of, and its validation by building them.

Each round records through ``RecordConfig`` and asks for help through ``HelpConfig``; a rounds run's
settings are checked by building every session it will run before anything starts, so each rule
(a fleet needs a predictor and operators who wait for it, parallel workers need the simulator, ...)
is written once, in ``recording/config.py``, and a rounds user sees it under the rounds flag names.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.recording.config import FleetConfig, RecordConfig, RecordDatasetConfig, StopConfig
from lerobot_sirius.references import PolicyRef, local_repo_id
from lerobot_sirius.risk.help import HelpConfig
from lerobot_sirius.risk.training import PRETRAINED_DIR
from lerobot_sirius.rounds.config import RoundsConfig
from lerobot_sirius.rounds.layout import RunLayout
from lerobot_sirius.teleop.config import Attention, GatedTeleopConfig, waits_for_requests

# Episode k of round r resets the world with seed + ROUND_SEED_STRIDE * r + k.
ROUND_SEED_STRIDE = 10_000
# ``record``'s flags that a rounds run spells differently (the others are the same in both).
RECORD_TO_ROUNDS_FLAGS = {"--workers": "--deployment.workers"}


def refitted(cfg: RoundsConfig, r: int) -> bool:
    """Whether round ``r`` deploys a predictor refitted on the run's own memory."""
    return cfg.risk.retrain and r >= 2


def round_predictor(cfg: RoundsConfig, layout: RunLayout, r: int) -> Path | None:
    """The predictor folder round ``r`` deploys with (None: no requests)."""
    if refitted(cfg, r):
        return layout.risk_run(r) / PRETRAINED_DIR
    return cfg.risk.path if r >= 1 else None


def round_help(cfg: RoundsConfig, layout: RunLayout, r: int) -> HelpConfig:
    """``record``'s ``--risk.*`` for round ``r``: every session of a run with requests stores the flag."""
    path = round_predictor(cfg, layout, r)
    return HelpConfig(path=path, threshold=cfg.risk.threshold if path else None, flag=cfg.risk.enabled)


def round_teleop(teleop: GatedTeleopConfig, help_cfg: HelpConfig) -> GatedTeleopConfig:
    """The operator of a round: one that waits for requests watches every frame when none can come."""
    if waits_for_requests(teleop) and not help_cfg.enabled:
        return dataclasses.replace(teleop, attention=Attention.ALWAYS)
    return teleop


def session_dataset(cfg: RoundsConfig, root: Path, name: str, episodes: int, r: int) -> RecordDatasetConfig:
    """Where and how a record session of the run writes: the simulator's fps and cameras, or the real
    robot's ``--dataset.*`` settings (task, fps, episode and reset times)."""
    common = {"repo_id": local_repo_id(f"{cfg.output_dir.name}_{name}"), "root": root,
              "num_episodes": episodes, "round": r}  # fmt: skip
    if cfg.robot is None:
        return RecordDatasetConfig(**common, fps=cfg.env.fps, video=bool(cfg.env.cameras))
    robot = cfg.dataset
    return RecordDatasetConfig(
        **common, fps=robot.fps, video=robot.video, single_task=robot.single_task,
        episode_time_s=robot.episode_time_s, reset_time_s=robot.reset_time_s,
    )  # fmt: skip


def session_config(
    cfg: RoundsConfig,
    dataset: RecordDatasetConfig,
    policy: Path | None,
    risk: HelpConfig | None = None,
    **options,
) -> RecordConfig:
    """A ``lerobot-sirius record`` session of the run: in the simulator, or on the run's robot."""
    risk = risk or HelpConfig()
    teleop = round_teleop(dataclasses.replace(cfg.teleop), risk)
    if hasattr(teleop, "task") and cfg.robot is None:
        teleop.task = cfg.env.task
    return RecordConfig(
        env=cfg.env if cfg.robot is None else None,
        robot=cfg.robot,
        teleop=teleop,
        policy=PolicyRef(path=policy, device=cfg.policy.device or "cpu"),
        dataset=dataset,
        resume=dataset.root.exists(),
        risk=risk,
        **options,
    )


def record_config(
    cfg: RoundsConfig, layout: RunLayout, r: int, episodes: int, policy: Path | None, stop_intv: int | None
) -> RecordConfig:
    """A ``lerobot-sirius record`` session appending to round ``r``'s dataset; failures are dropped from
    it, and a deployment round keeps them aside for the risk predictor (``RunLayout.dropped``)."""
    dataset = session_dataset(cfg, layout.round_dataset(r), f"round_{r:03d}", episodes, r)
    dataset.keep_failed = False
    dataset.dropped_root = layout.dropped(r) if r >= 1 else None
    stop = StopConfig(intv_frames=stop_intv)
    seed = cfg.seed + ROUND_SEED_STRIDE * r
    help_cfg, log = round_help(cfg, layout, r), layout.outcomes(r)
    fleet = dataclasses.replace(cfg.fleet, timeline=layout.fleet_timeline(r)) if r >= 1 else FleetConfig()
    return session_config(
        cfg, dataset, policy, help_cfg, stop=stop, seed=seed, outcomes_log=log,
        workers=cfg.deployment.workers, fleet=fleet,
    )  # fmt: skip


def rounds_flags(message: str) -> str:
    """A ``record`` error message with its flags spelled as a rounds run spells them."""
    for record_flag, rounds_flag in RECORD_TO_ROUNDS_FLAGS.items():
        message = re.sub(rf"(?<![\w.]){re.escape(record_flag)}\b", rounds_flag, message)
    return message


def check_sessions(cfg: RoundsConfig) -> None:
    """Build the demonstration session and every round's deployment session the run will record; the
    first rule one breaks is raised as one line naming the session and the rounds flags at fault."""
    if cfg.data.from_dir is not None:
        return
    layout = RunLayout(Path(cfg.output_dir))
    episodes = cfg.deployment.num_episodes or cfg.deployment.max_episodes
    sessions = [] if cfg.warm_start.dataset is not None else [(0, max(1, cfg.warm_start.num_demos), None)]
    sessions += [(r, episodes, layout.policy_run(r - 1)) for r in range(1, cfg.rounds + 1)]
    for r, count, policy in sessions:
        try:
            record_config(cfg, layout, r, count, policy, None)
        except SiriusDataError as error:
            name = "the warm-start demonstrations" if r == 0 else f"round {r}'s deployment"
            raise SiriusDataError(f"{name}: {rounds_flags(str(error))}") from None
