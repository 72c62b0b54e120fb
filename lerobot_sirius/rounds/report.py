"""What a rounds run reports: the per-round table, ``results.json`` and the plots.

Row ``r`` describes the state after round ``r``: the memory (demos plus the deployment rounds kept so
far), the policy pi_(r+1) trained on it and its autonomous success, and the workload of round ``r``'s
deployment (row 0 is the warm start, which has no deployment).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from lerobot_sirius.data.frames import FrameLabels
from lerobot_sirius.formatting import format_table
from lerobot_sirius.rounds.layout import write_atomic
from lerobot_sirius.viz.figure import FigureConfig, class_legend, draw_timelines


@dataclass
class RoundResult:
    round: int
    policy: str
    # Autonomous success of the policy trained after this round, on the report trials: the chosen
    # checkpoint's rate and 95 % CI, the number of trials, and the mean over the top-k checkpoints.
    success_rate: float
    success_ci: tuple[float, float]
    eval_episodes: int
    top_k_mean: float
    # Workload of this round's deployment (None for round 0). Team success counts every attempt,
    # the failed ones that were dropped from the data included.
    team_success_rate: float | None
    attempts: int
    dropped_failed: int
    intervention_ratio: float | None
    intervention_frequency: float | None
    mean_intervention_length: float | None
    deployment_episodes: int
    deployment_frames: int
    # Memory the policy was trained on.
    memory_episodes: int
    memory_frames: int
    class_shares: dict[str, float] = field(default_factory=dict)
    train_time_s: float = 0.0
    deploy_time_s: float = 0.0
    # The policy that collected this round (pi_r under the rounds protocol, pi_(r-1) under parallel).
    deployed_policy: str | None = None
    # Under ``--eval.checkpoints=last_k``: each evaluated checkpoint's success (step order), and whether
    # the last one beat the earliest on the same trials (paired 95 % interval above 0); None otherwise.
    checkpoint_success: list[float] | None = None
    still_learning: bool | None = None
    # The operator's effort in this round's attempts (docs/risk.md): frames watched per robot frame,
    # help requests per attempt, failures it never stepped into; and the held-out AUROC (with its
    # positive / negative frame counts) of the risk predictor refitted for this round, if any.
    attention: float | None = None
    help_requests_per_attempt: float | None = None
    missed_failures: int = 0
    risk_auroc: float | None = None
    risk_frames: tuple[int, int] | None = None
    # A fleet round (``--fleet.*``): fleet_metrics of its attempts (per robot, and ROHE).
    fleet: dict | None = None


RESULT_FIELDS = tuple(RoundResult.__dataclass_fields__)


def write_results(path: Path, rows: list[RoundResult], meta: dict) -> Path:
    """``results.json``: the run's settings and one object per round."""
    return write_atomic(path, json.dumps({**meta, "rounds": [asdict(r) for r in rows]}, indent=2))


def results_table(rows: list[RoundResult]) -> str:
    """The per-round table printed at the end of a run."""
    headers = [
        "round",
        "policy",
        "success",
        "95% CI",
        "team success",
        "dropped",
        "intv ratio",
        "intv freq",
        "intv len",
        "memory eps",
        "memory frames",
        "train s",
        "learning",
    ]
    body = [
        [
            r.round,
            r.policy,
            r.success_rate,
            f"{r.success_ci[0]:.2f}-{r.success_ci[1]:.2f}",
            r.team_success_rate,
            r.dropped_failed if r.round > 0 else None,
            r.intervention_ratio,
            r.intervention_frequency,
            r.mean_intervention_length,
            r.memory_episodes,
            r.memory_frames,
            f"{r.train_time_s:.1f}",
            {True: "still", False: "flat", None: "-"}[r.still_learning],
        ]
        for r in rows
    ]
    return format_table(headers, body)


def help_table(rows: list[RoundResult]) -> str:
    """The operator's effort and the predictor per deployment round (for runs with ``--risk.*``)."""
    rounds = [r for r in rows if r.round > 0]
    headers = ["round", "team success", "intv ratio", "attention", "requests/attempt", "missed", "risk AUROC",
               "risk pos/neg"]  # fmt: skip
    body = [
        [r.round, r.team_success_rate, r.intervention_ratio, r.attention, r.help_requests_per_attempt,
         r.missed_failures, r.risk_auroc, "-" if r.risk_frames is None else "/".join(map(str, r.risk_frames))]
        for r in rounds
    ]  # fmt: skip
    return format_table(headers, body)


def fleet_table(rows: list[RoundResult]) -> str:
    """Per fleet round and robot: attempts, team success, attention, frames waited, missed failures,
    ROHE per 1000 frames of human time, over watched and driven frames and over driven frames only
    (the fleet's row scaled by operators / robots)."""
    headers = ["round", "robot", "attempts", "team success", "attention", "waited", "missed",
               "ROHE x1000", "ROHE teleop x1000"]  # fmt: skip
    body = []
    for r in rows:
        if r.fleet is None:
            continue
        for robot in [*r.fleet["per_robot"], {**r.fleet, "robot": f"fleet ({r.fleet['operators']} op.)"}]:
            body.append([r.round, robot["robot"], robot["attempts"], robot["team_success_rate"],
                         robot["attention"], robot["waited_frames"], robot["missed_failures"],
                         1000 * robot["rohe"], 1000 * robot["rohe_teleop"]])  # fmt: skip
    return format_table(headers, body)


def _series(rows: list[RoundResult], name: str) -> tuple[np.ndarray, np.ndarray]:
    """Rounds and values of one metric, skipping rounds where it is undefined."""
    pairs = [(r.round, getattr(r, name)) for r in rows if getattr(r, name) is not None]
    return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs], dtype=float)


def _save(fig: Figure, path: Path) -> Path:
    fig.tight_layout()
    return _save_laid_out(fig, path)


def _save_laid_out(fig: Figure, path: Path) -> Path:
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")  # written aside, then renamed into place
    fig.savefig(tmp, dpi=120)
    tmp.replace(path)
    return path


def plot_success(rows: list[RoundResult], path: Path) -> Path:
    """Autonomous success (with 95 % CI) of the policy after each round, and team success per round."""
    fig = Figure(figsize=(5, 3.4))
    draw_success(fig.add_subplot(), rows)
    return _save(fig, path)


def plot_overview(rows: list[RoundResult], deployments: FrameLabels, path: Path) -> Path:
    """What a run made, in one picture (the README's): success per round beside the intervention
    timelines of every deployment round."""
    config = FigureConfig()
    episodes = int(np.unique(deployments.episode_index).size)
    height = min(config.max_height_inches / 3, 2.0 + config.row_inches * episodes)
    fig = Figure(figsize=(12, max(3.8, height)))
    success, timelines = fig.subplots(1, 2, width_ratios=(1, 2))
    draw_success(success, rows)
    success.set_title("success after each round")
    draw_timelines(timelines, deployments, config, "deployments: who controlled each frame")
    class_legend(fig)
    fig.tight_layout(rect=(0, config.legend_inches / fig.get_figheight(), 1, 1))
    return _save_laid_out(fig, path)


def draw_success(ax: Axes, rows: list[RoundResult]) -> None:
    """Autonomous success with its 95 % CI per round, and team success, on ``ax``."""
    x = np.array([r.round for r in rows])
    y = np.array([r.success_rate for r in rows])
    err = np.array([[r.success_rate - r.success_ci[0], r.success_ci[1] - r.success_rate] for r in rows]).T
    ax.errorbar(x, y, yerr=err, marker="o", capsize=4, label="autonomous (policy after round)")
    tx, ty = _series(rows, "team_success_rate")
    if tx.size:
        ax.plot(tx, ty, marker="s", linestyle="--", label="team (robot + operator)")
    ax.set(xlabel="round", ylabel="success rate", ylim=(-0.02, 1.02), xticks=x)
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)


def plot_intervention_ratio(rows: list[RoundResult], path: Path) -> Path:
    """Share of deployment frames under human control, per round."""
    fig = Figure(figsize=(5, 3.4))
    ax = fig.add_subplot()
    x, y = _series(rows, "intervention_ratio")
    ax.bar(x, y, color="#d95f02")
    ax.set(xlabel="round", ylabel="intervention ratio (INTV / frames)", xticks=x if x.size else [])
    ax.grid(alpha=0.3, axis="y")
    return _save(fig, path)


def plot_intervention_frequency_length(rows: list[RoundResult], path: Path) -> Path:
    """Intervention segments per episode and frames per segment, per round."""
    fig = Figure(figsize=(8, 3.4))
    for i, (name, label) in enumerate(
        [
            ("intervention_frequency", "interventions per episode"),
            ("mean_intervention_length", "frames per intervention"),
        ]
    ):
        ax = fig.add_subplot(1, 2, i + 1)
        x, y = _series(rows, name)
        ax.bar(x, y, color="#7570b3")
        ax.set(xlabel="round", ylabel=label, xticks=x if x.size else [])
        ax.grid(alpha=0.3, axis="y")
    return _save(fig, path)
