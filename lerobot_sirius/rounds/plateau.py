"""Whether a run's pi_1 trains long enough to reach the plateau of its measured learning curve.

``scripts/bench_convergence.py`` measures pi_1's success against training windows (steps x batch) for
several ``bc_rnn`` widths and batch sizes on the README main job's warm-start demonstrations, and
writes each setting's plateau (docs/benchmarks.md, "Learning curves") to ``plateaus.json`` beside
this module. A run whose setting was measured learns from its banner whether its pi_1 is trained to
that plateau or is a smoke run whose policies are still learning.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from lerobot_sirius.rounds.config import RoundsConfig

PLATEAUS_FILE = Path(__file__).with_name("plateaus.json")
WHERE = 'docs/benchmarks.md, "Learning curves"'


@dataclass(frozen=True)
class MeasuredSetting:
    """One measured learning curve's setting and the plateau it showed (None: not on its grid)."""

    task: str
    num_demos: int
    demo_frames: int
    rnn_num_layers: int
    rnn_hidden_dim: int
    optimizer_lr: float
    batch_size: int
    plateau_samples: int | None
    training_seeds: int
    largest_samples: int

    def matches(self, cfg: RoundsConfig) -> bool:
        """Whether ``cfg``'s pi_1 is this setting: task, low-dim inputs, demos, bc_rnn sizes, lr, batch."""
        policy = cfg.policy
        return (
            cfg.robot is None
            and cfg.warm_start.dataset is None
            and cfg.warm_start.policy is None
            and cfg.task_name == self.task
            and not getattr(cfg.env, "cameras", [])
            and cfg.warm_start.num_demos == self.num_demos
            and policy.type == "bc_rnn"
            and (policy.rnn_num_layers, policy.rnn_hidden_dim) == (self.rnn_num_layers, self.rnn_hidden_dim)
            and policy.optimizer_lr == self.optimizer_lr
            and cfg.train.batch_size == self.batch_size
        )


def measured_settings(path: Path = PLATEAUS_FILE) -> list[MeasuredSetting]:
    """The settings whose learning curves were measured (none where the file does not exist)."""
    if not path.exists():
        return []
    return [MeasuredSetting(**entry) for entry in json.loads(path.read_text())["settings"]]


def pi1_samples(cfg: RoundsConfig, setting: MeasuredSetting) -> int:
    """Training windows pi_1 of ``cfg`` sees, its memory taken as the measured demonstrations."""
    return cfg.train.budget(setting.demo_frames) * cfg.train.batch_size


def plateau_text(cfg: RoundsConfig, path: Path = PLATEAUS_FILE) -> str:
    """The banner's line on pi_1's training budget against its setting's measured plateau."""
    found = [s for s in measured_settings(path) if s.matches(cfg)]
    if not found:
        return f"  learning curve: none measured for this pi_1 setting ({WHERE})"
    setting = found[0]
    samples = pi1_samples(cfg, setting)
    trained = f"  learning curve: pi_1 trains {samples / 1000:.0f}k windows"
    if setting.plateau_samples is None:
        return (
            f"{trained}; this setting has not plateaued within the {setting.largest_samples / 1000:.0f}k "
            f"measured: OFF its plateau, a smoke run whose policies are still learning ({WHERE})"
        )
    seeds = f"{setting.training_seeds} training seed{'s' if setting.training_seeds > 1 else ''}"
    plateau = f"the plateau of its setting (from {setting.plateau_samples / 1000:.0f}k, {seeds})"
    if samples < setting.plateau_samples:
        return f"{trained}, OFF {plateau}: a smoke run whose policies are still learning ({WHERE})"
    return f"{trained}, on {plateau}; {WHERE}"
