"""A fleet of N robots with fewer operators against one operator per robot: the same policy, predictor
and seeds.

For each operator count in ``--operators`` it records ``--episodes`` attempts on a fleet of ``--robots``
simulated robots with ``lerobot-sirius record --fleet.robots=N --fleet.operators=M`` (failed attempts
kept, so every setting makes the attempts of seeds ``--seed ..``), operators called by help requests
(``--teleop.attention=on_request``). Printed per setting and robot: attempts, team success (95 %
Wilson CI), the operators' attention (frames watched per robot frame), frames spent waiting for a
busy operator, missed failures, and the return on human effort (docs/risk.md, "A fleet"). Writes the
JSON and, with ``--plot``, each setting's timeline (who was alone, waiting, watched or driven).

    python scripts/bench_fleet.py --policy RUN/policies/policy_001/checkpoints/last/pretrained_model \\
        --risk RISK/pretrained_model --task NutAssemblySquare --episode-length 400 --episodes 20 \\
        --robots 4 --operators 1 4 --json outputs/bench_fleet.json --plot outputs/bench_fleet.png
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from bench_attention import gated_record_argv, run_record
from matplotlib.colors import ListedColormap

from lerobot_sirius.evaluation import wilson_interval
from lerobot_sirius.formatting import format_table
from lerobot_sirius.recording.fleet import RobotState

STATE_COLOURS = {
    RobotState.ALONE: "#dddddd",
    RobotState.WAITING: "#e41a1c",
    RobotState.WATCHED: "#ffb000",
    RobotState.DRIVEN: "#377eb8",
}


def record_fleet(args: argparse.Namespace, operators: int, root: Path) -> dict:
    """One fleet session with ``operators`` operators; its fleet summary and timeline."""
    timeline = root.with_suffix(".timeline.json")
    argv = [
        *gated_record_argv(args, "on_request", root),
        f"--fleet.robots={args.robots}", f"--fleet.operators={operators}", f"--fleet.timeline={timeline}",
    ]  # fmt: skip
    start = time.perf_counter()
    summary = run_record(argv, f"operators={operators}")
    return {
        **summary["fleet"],
        "wall_s": time.perf_counter() - start,
        "timeline": robot_strings(json.loads(timeline.read_text())["frames"]),
    }


def robot_strings(frames: list[list[int]]) -> list[str]:
    """The timeline as one string per robot, a ``RobotState`` digit per frame (compact in the JSON)."""
    return ["".join(str(f[i]) for f in frames) for i in range(len(frames[0]))] if frames else []


def rows_of(setting: dict) -> list[list]:
    """Table rows: one per robot, then the fleet."""
    rows = []
    for robot in [*setting["per_robot"], {**setting, "robot": "fleet"}]:
        low, high = wilson_interval(robot["successes"], robot["attempts"]) if robot["attempts"] else (0, 0)
        rows.append([
            setting["operators"], robot["robot"], robot["attempts"], robot["team_success_rate"],
            f"{low:.2f}-{high:.2f}", robot["attention"], robot["waited_frames"], robot["missed_failures"],
            1000 * robot["rohe"],
        ])  # fmt: skip
    return rows


def plot_timelines(settings: list[dict], path: Path) -> None:
    """One strip per setting: robots by frame of the fleet's clock, coloured by state."""
    fig, axes = plt.subplots(
        len(settings), 1, figsize=(10, 1.2 + 0.5 * len(settings) * settings[0]["robots"])
    )
    cmap = ListedColormap([STATE_COLOURS[s] for s in RobotState])
    for ax, setting in zip(np.atleast_1d(axes), settings, strict=True):
        states = np.array([[int(c) for c in robot] for robot in setting["timeline"]])
        ax.imshow(states, aspect="auto", interpolation="nearest", cmap=cmap, vmin=0, vmax=len(RobotState) - 1)
        ax.set_yticks(range(states.shape[0]), [f"robot {i}" for i in range(states.shape[0])])
        ax.set_title(f"{setting['robots']} robots, {setting['operators']} operator(s)", fontsize=9)
    np.atleast_1d(axes)[-1].set_xlabel("frame of the fleet's clock (20 per second)")
    handles = [plt.Rectangle((0, 0), 1, 1, color=STATE_COLOURS[s]) for s in RobotState]
    fig.legend(handles, [s.name.lower() for s in RobotState], loc="upper right", ncol=4, fontsize=8)
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--policy", type=Path, required=True, help="pretrained_model folder of the deployed policy"
    )
    parser.add_argument("--risk", type=Path, required=True, help="risk-train pretrained_model folder")
    parser.add_argument("--threshold", type=float, default=None, help="default: the predictor's own")
    parser.add_argument("--task", default="Lift")
    parser.add_argument("--episode-length", type=int, default=200)
    parser.add_argument("--episodes", type=int, default=12, help="attempts per setting (the fleet's, in all)")
    parser.add_argument("--robots", type=int, default=4)
    parser.add_argument("--operators", type=int, nargs="+", default=[1, 4])
    parser.add_argument("--seed", type=int, default=50_000)
    parser.add_argument("--attention-frames", type=int, default=40)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--plot", type=Path, default=None, help="PNG of the timelines")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        settings = [record_fleet(args, m, Path(tmp) / f"operators{m}") for m in args.operators]
    headers = ["operators", "robot", "attempts", "team success", "95% CI", "attention", "waited frames",
               "missed", "ROHE x1000"]  # fmt: skip
    print(format_table(headers, [row for s in settings for row in rows_of(s)]))
    for s in settings:
        print(
            f"{s['operators']} operator(s): {s['clock_frames']} frames of the fleet's clock, operators busy "
            f"{s['operators_busy']:.2f}, wall {s['wall_s']:.0f} s"
        )
    if args.plot is not None:
        plot_timelines(settings, args.plot)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        options = {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}
        args.json.write_text(json.dumps({"settings": options, "fleets": settings}, indent=2))


if __name__ == "__main__":
    main()
