"""A fleet of N robots with fewer operators against one operator per robot: the same policy, predictor
and seeds, under each allocator (docs/risk.md, "A fleet").

For each robot count in ``--robots``, operator count in ``--operators`` (at most the robots),
allocator in ``--allocators`` and fleet seed in ``--fleet-seeds``, it records one fleet session with
``lerobot-sirius record --fleet.robots=N --fleet.operators=M --fleet.allocator=A`` (failed attempts
kept), operators called by help requests (``--teleop.attention=on_request``). ``risk_preempt`` is
``risk`` with pre-emption after ``--min-intervention-frames``; ``--reset-frames`` gives every
allocator hard resets. A session makes
``--episodes`` attempts, or, with ``--horizon-frames T``, runs T frames of the fleet's clock
(Fleet-DAgger's fixed time). With M = N nobody waits, so that setting (always-watch) runs once, under
the first allocator. Fleet seed k starts the attempt seeds at ``--seed + 1000 k``; every allocator
sees the same ones.

Printed per setting and robot: attempts, team success (95 % Wilson CI), attention, waited frames,
missed failures and ROHE; with several fleet seeds, per (N, M, allocator) the mean over seeds (95 %
t interval) of throughput, team success, both ROHEs, attention, missed failures and idle share, and
each allocator minus the first, paired by seed. Writes the JSON and, with ``--plot``, the timelines
of fleet seed 0. With ``--out DIR`` each session's result is kept there and a rerun skips it; the
folder keeps the flags its sessions ran with too (and a digest of the policy's and predictor's
weights), and a rerun with other ones is refused.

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
from dataclasses import dataclass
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
from tqdm import tqdm

from lerobot_sirius.evaluation import wilson_interval
from lerobot_sirius.formatting import format_table
from lerobot_sirius.recording.config import Allocator
from lerobot_sirius.recording.fleet import RobotState
from lerobot_sirius.rounds.stages import weights_sha256
from lerobot_sirius.statistics import t_interval

STATE_COLOURS = {
    RobotState.ALONE: "#dddddd",
    RobotState.WAITING: "#e41a1c",
    RobotState.WATCHED: "#ffb000",
    RobotState.DRIVEN: "#377eb8",
    RobotState.RESETTING: "#4daf4a",
}


# Attempts a fixed-time session may make: the fleet's clock, not this cap, ends it.
FIXED_TIME_ATTEMPTS = 100_000
SEED_STRIDE = 1000
# The bench's name for riskiest-first with pre-emption (--fleet.allocator=risk and
# --fleet.min_intervention_frames), compared like an allocator of its own.
RISK_PREEMPT = "risk_preempt"
ALLOCATOR_CHOICES = [*(a.value for a in Allocator), RISK_PREEMPT]


@dataclass(frozen=True)
class Setting:
    robots: int
    operators: int
    allocator: str
    fleet_seed: int

    @property
    def name(self) -> str:
        return f"N{self.robots}_M{self.operators}_{self.allocator}_s{self.fleet_seed}"


def settings_of(args: argparse.Namespace) -> list[Setting]:
    """Every (N, M, allocator, seed) to run; M = N once, under the first allocator."""
    out = []
    for n in args.robots:
        for m in [m for m in args.operators if m <= n]:
            for allocator in args.allocators if m < n else args.allocators[:1]:
                out += [Setting(n, m, allocator, k) for k in args.fleet_seeds]
    return out


def allocator_flags(allocator: str, args: argparse.Namespace) -> list[str]:
    """``record``'s flags for one of ``ALLOCATOR_CHOICES``."""
    if allocator != RISK_PREEMPT:
        return [f"--fleet.allocator={allocator}"]
    return [
        f"--fleet.allocator={Allocator.RISK}",
        f"--fleet.min_intervention_frames={args.min_intervention_frames}",
    ]


def record_fleet(args: argparse.Namespace, setting: Setting, root: Path) -> dict:
    """One fleet session; its fleet summary and timeline."""
    timeline = root.with_suffix(".timeline.json")
    seeded = argparse.Namespace(**{**vars(args), "seed": args.seed + SEED_STRIDE * setting.fleet_seed})
    if args.horizon_frames is not None:
        seeded.episodes = FIXED_TIME_ATTEMPTS
    argv = [
        *gated_record_argv(seeded, "on_request", root),
        f"--fleet.robots={setting.robots}", f"--fleet.operators={setting.operators}",
        *allocator_flags(setting.allocator, args), f"--fleet.timeline={timeline}",
        f"--fleet.judge_waiting={str(args.judge_waiting).lower()}",
        f"--fleet.reset_frames={args.reset_frames}",
        *([f"--fleet.horizon_frames={args.horizon_frames}"] if args.horizon_frames is not None else []),
    ]  # fmt: skip
    start = time.perf_counter()
    summary = run_record(argv, setting.name)
    return {
        **summary["fleet"],
        "allocator": setting.allocator,
        "fleet_seed": setting.fleet_seed,
        "wall_s": time.perf_counter() - start,
        "timeline": robot_strings(json.loads(timeline.read_text())["frames"]),
    }


# The flags that name a sweep rather than shape its sessions; every other one must match a kept --out.
SWEEP_FLAGS = ("robots", "operators", "allocators", "fleet_seeds", "out", "json", "plot")


def check_out(args: argparse.Namespace) -> None:
    """Keep in ``--out`` the flags its sessions ran with and the sha256 of the weights they deployed
    (a model saved again in place counts as another flag value), and refuse to mix sessions of other
    ones."""
    shaping = {k: str(v) for k, v in vars(args).items() if k not in SWEEP_FLAGS}
    shaping |= {"policy_weights": weights_sha256(args.policy), "risk_weights": weights_sha256(args.risk)}
    kept = args.out / "bench_flags.json"
    old = json.loads(kept.read_text()) if kept.is_file() else shaping
    differ = sorted(k for k in shaping.keys() | old.keys() if shaping.get(k) != old.get(k))
    if differ:
        raise SystemExit(
            f"--out={args.out} holds sessions run with other flags ({', '.join(differ)}): use another --out"
        )
    args.out.mkdir(parents=True, exist_ok=True)
    kept.write_text(json.dumps(shaping, indent=1, sort_keys=True))


def cached_fleet(args: argparse.Namespace, setting: Setting, tmp: Path) -> dict:
    """``record_fleet``, kept in ``--out`` (when given) so that a rerun skips it."""
    cache = None if args.out is None else args.out / f"{setting.name}.json"
    if cache is not None and cache.is_file():
        return json.loads(cache.read_text())
    result = record_fleet(args, setting, tmp / setting.name)
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        cache.write_text(json.dumps(result))
    return result


SUMMARY_KEYS = ("throughput", "team_success_rate", "rohe", "rohe_teleop", "attention", "missed_failures",
                "idle_share")  # fmt: skip


def over_seeds(fleets: list[dict], args: argparse.Namespace) -> list[dict]:
    """Per (N, M, allocator): the mean over fleet seeds of ``SUMMARY_KEYS`` with a 95 % t interval, and
    throughput and ROHE minus the first allocator's, paired by seed."""
    groups: dict[tuple, dict[int, dict]] = {}
    for f in fleets:
        groups.setdefault((f["robots"], f["operators"], f["allocator"]), {})[f["fleet_seed"]] = f
    out = []
    for (n, m, allocator), by_seed in groups.items():
        bounds_seen = [f["capacity"]["robots_per_operator_bound"] for f in by_seed.values()]
        row = {"robots": n, "operators": m, "allocator": allocator, "seeds": sorted(by_seed),
               "capacity_bound": t_interval(bounds_seen, (0, float("inf"))).as_dict()}  # fmt: skip
        for key in SUMMARY_KEYS:
            bounds = (
                (0.0, 1.0) if key in ("team_success_rate", "attention", "idle_share") else (0, float("inf"))
            )
            row[key] = t_interval([f[key] for f in by_seed.values()], bounds).as_dict()
        base = groups.get((n, m, args.allocators[0]))
        if base is not None and allocator != args.allocators[0]:
            for key in ("throughput", "rohe", "rohe_teleop"):
                paired = [by_seed[k][key] - base[k][key] for k in by_seed if k in base]
                row[f"{key}_minus_{args.allocators[0]}"] = t_interval(
                    paired, (-float("inf"), float("inf"))
                ).as_dict()
        out.append(row)
    return out


def summary_rows(summary: list[dict], first: str) -> list[list]:
    def cell(e: dict, scale: float = 1.0) -> str:
        if e["mean"] is None:
            return "-"
        if e["low"] is None:
            return f"{scale * e['mean']:.2f}"
        return f"{scale * e['mean']:.2f} [{scale * e['low']:.2f}, {scale * e['high']:.2f}]"

    return [[r["robots"], r["operators"], r["allocator"], cell(r["throughput"]), cell(r["team_success_rate"]),
             cell(r["rohe"], 1000), cell(r["rohe_teleop"], 1000), cell(r["attention"]),
             cell(r["missed_failures"]),
             cell(r["idle_share"]), cell(r["capacity_bound"]),
             cell(r[f"throughput_minus_{first}"]) if f"throughput_minus_{first}" in r else "-"]
            for r in summary]  # fmt: skip


def robot_strings(frames: list[list[int]]) -> list[str]:
    """The timeline as one string per robot, a ``RobotState`` digit per frame (compact in the JSON)."""
    return ["".join(str(f[i]) for f in frames) for i in range(len(frames[0]))] if frames else []


def rows_of(setting: dict) -> list[list]:
    """Table rows: one per robot, then the fleet."""
    rows = []
    for robot in [*setting["per_robot"], {**setting, "robot": "fleet"}]:
        low, high = wilson_interval(robot["successes"], robot["attempts"]) if robot["attempts"] else (0, 0)
        rows.append([
            setting["robots"], setting["operators"], setting.get("allocator", "risk"),
            setting.get("fleet_seed", 0), robot["robot"], robot["attempts"], robot["team_success_rate"],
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
        allocator = setting.get("allocator", "risk")
        title = f"{setting['robots']} robots, {setting['operators']} operator(s), {allocator}"
        ax.set_title(title, fontsize=9)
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
    parser.add_argument("--robots", type=int, nargs="+", default=[4])
    parser.add_argument("--operators", type=int, nargs="+", default=[1, 4])
    parser.add_argument("--allocators", nargs="+", choices=ALLOCATOR_CHOICES, default=["risk"],
                        help=f"the first is the one the others are compared with; {RISK_PREEMPT}: risk with "
                             "pre-emption after --min-intervention-frames")  # fmt: skip
    parser.add_argument("--min-intervention-frames", type=int, default=40,
                        help=f"{RISK_PREEMPT}'s --fleet.min_intervention_frames")  # fmt: skip
    parser.add_argument("--reset-frames", type=int, default=0, help="--fleet.reset_frames (hard resets)")
    parser.add_argument("--fleet-seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--horizon-frames", type=int, default=None, help="fixed time instead of --episodes")
    parser.add_argument("--judge-waiting", action="store_true", help="--fleet.judge_waiting=true")
    parser.add_argument("--out", type=Path, default=None, help="keep each session's result here (resumable)")
    parser.add_argument("--seed", type=int, default=50_000)
    parser.add_argument("--attention-frames", type=int, default=40)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--plot", type=Path, default=None, help="PNG of the timelines")
    args = parser.parse_args()
    if args.out is not None:
        check_out(args)
    with tempfile.TemporaryDirectory() as tmp:
        settings = [
            cached_fleet(args, s, Path(tmp)) for s in tqdm(settings_of(args), desc="fleets", unit="fleet")
        ]
    headers = ["robots", "operators", "allocator", "fleet seed", "robot", "attempts", "team success", "CI",
               "attention", "waited frames", "missed", "ROHE x1000"]  # fmt: skip
    print(format_table(headers, [row for s in settings for row in rows_of(s)]))
    for s in settings:
        print(
            f"N={s['robots']} M={s['operators']} {s['allocator']} seed {s['fleet_seed']}: "
            f"{s['clock_frames']} frames of the fleet's clock, throughput {s['throughput']}, "
            f"operators busy {s['operators_busy']:.2f}, "
            f"wall {s['wall_s']:.0f} s"
        )
    summary = over_seeds(settings, args)
    first = args.allocators[0]
    headers = ["robots", "operators", "allocator", "throughput", "team success", "ROHE x1000",
               "ROHE teleop x1000", "attention", "missed", "idle share", "bound (robots/operator)",
               f"throughput - {first}"]  # fmt: skip
    print(f"\nover fleet seeds {args.fleet_seeds} (mean, 95 % t interval)")
    print(format_table(headers, summary_rows(summary, first)))
    if args.plot is not None:
        plot_timelines([s for s in settings if s["fleet_seed"] == args.fleet_seeds[0]], args.plot)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        options = {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}
        args.json.write_text(
            json.dumps({"settings": options, "summary": summary, "fleets": settings}, indent=2)
        )


if __name__ == "__main__":
    main()
