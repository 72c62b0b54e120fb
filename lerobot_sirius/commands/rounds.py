"""``lerobot-sirius rounds --config_path=configs/<experiment>.yaml``: warm start + R deployment rounds.

Flags override the YAML file (``--rounds=2``, ``--method=iwr``, ``--teleop.type=spacemouse``, ...).
Rerunning the same command continues after the last finished stage. ``--data.from=DIR`` trains and
evaluates on the round datasets of another run instead of recording new ones.
"""

from __future__ import annotations

from pathlib import Path

import draccus

from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.plugins import register_lerobot_robots
from lerobot_sirius.rounds.config import RoundsConfig
from lerobot_sirius.rounds.layout import RunLayout
from lerobot_sirius.rounds.pipeline import run_rounds
from lerobot_sirius.rounds.plateau import plateau_text
from lerobot_sirius.rounds.report import fleet_table, help_table, results_table
from lerobot_sirius.rounds.sessions import check_sessions
from lerobot_sirius.run_lock import run_lock

CONFIG_PATH_FLAG = "--config_path="


def parse_args(argv: list[str]) -> RoundsConfig:
    """``RoundsConfig`` from an optional ``--config_path`` YAML file and flags (``--data.from`` accepted)."""
    register_lerobot_robots()
    config_path = None
    args = []
    for arg in argv:
        if arg.startswith(CONFIG_PATH_FLAG):
            config_path = arg.removeprefix(CONFIG_PATH_FLAG)
        else:
            args.append(arg.replace("--data.from=", "--data.from_dir=", 1))
    if config_path is not None and not Path(config_path).is_file():
        raise SiriusDataError(f"--config_path={config_path}: no such file")
    cfg = draccus.parse(config_class=RoundsConfig, config_path=config_path, args=args)
    check_sessions(cfg)
    return cfg


def budget_text(cfg: RoundsConfig) -> str:
    """Each policy's training budget in words."""
    if cfg.train.epochs is None:
        return f"{cfg.train.steps} training steps"
    cap = f", at most {cfg.train.max_steps} steps" if cfg.train.max_steps is not None else ""
    return f"{cfg.train.epochs:g} passes over the memory (batch {cfg.train.batch_size}{cap})"


def help_text(cfg: RoundsConfig) -> str | None:
    """Who the operators watch, where the robot asks for help (None: one operator watching everything)."""
    if not cfg.risk.enabled:
        return None
    predictor = str(cfg.risk.path) if cfg.risk.path else "none in round 1"
    refit = ", refitted each round from round 2" if cfg.risk.retrain else ""
    attention = getattr(cfg.teleop, "attention", None)
    watched = f"attention {attention}, " if attention else ""
    fleet = (
        f"a fleet of {cfg.fleet.robots} robots with {cfg.fleet.operators} operator(s), "
        if cfg.fleet.enabled
        else ""
    )
    return f"  deployment: {fleet}{watched}help requests from {predictor}{refit}"


def banner(cfg: RoundsConfig) -> str:
    """What is about to run, where it goes, and roughly how long it takes."""
    operator = getattr(cfg.teleop, "type", None) or type(cfg.teleop).__name__
    source = f"deployment data from {cfg.source_dir}" if cfg.source_dir else f"operator {operator}"
    deployment = help_text(cfg)
    return "\n".join([
        f"lerobot-sirius rounds: {cfg.method} on {cfg.task_name}, {cfg.rounds} rounds, {source}",
        *([deployment] if deployment else []),
        f"  policy {cfg.policy.type}, {budget_text(cfg)} per policy, "
        f"{cfg.eval.n_episodes} evaluation trials per policy",
        plateau_text(cfg),
        f"  output {cfg.output_dir} (rerun the same command to resume)",
        f"  expected run time: about {cfg.estimated_minutes():.0f} min "
        + ("on a 2-core CPU" if cfg.robot is None else "(robot episodes in real time, training at --pace)"),
    ])  # fmt: skip


def closing(cfg: RoundsConfig) -> str:
    """Where the results are and how to look at them."""
    layout = RunLayout(Path(cfg.output_dir))
    lines = [f"results: {layout.results}", f"plots:   {layout.plots}/"]
    if cfg.rerun:
        lines.append(f"rerun:   rerun {layout.recording}")
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    cfg = parse_args(argv)
    print(banner(cfg), flush=True)
    with run_lock(cfg.output_dir):
        rows = run_rounds(cfg)
    print(f"\n{cfg.method} on {cfg.task_name}:\n")
    print(results_table(rows))
    if cfg.risk.enabled:
        print("\nhelp requests (docs/risk.md):\n\n" + help_table(rows))
    if cfg.fleet.enabled:
        print(
            f"\nfleet of {cfg.fleet.robots} robots, {cfg.fleet.operators} operators:\n\n" + fleet_table(rows)
        )
    print("\n" + closing(cfg))
    return 0
