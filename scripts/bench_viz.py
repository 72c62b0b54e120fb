"""Benchmark ``lerobot-sirius viz`` on a large low-dimensional multi-round dataset (headless, ``--save``).

The dataset is a real LeRobotDataset: a block of deployment episodes over several rounds, with
interventions thinning out round by round, written through LeRobot, then copied ``--copies`` times
with LeRobot's aggregation. Measured: the whole ``viz --save`` run (labels, timelines, workload and
rollout series for every frame), the same without the rollout, the timeline figure, and .rrd sizes.

    python scripts/bench_viz.py --frames 200000 --json outputs/bench_viz.json
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.data.memory_store import merge_rounds
from lerobot_sirius.data.round_dataset import read_labels
from lerobot_sirius.formatting import format_table
from lerobot_sirius.references import DatasetRef
from lerobot_sirius.testing.datasets import write_dataset
from lerobot_sirius.viz.figure import save_timeline_figure
from lerobot_sirius.viz.session import VizConfig, visualize


def episode_classes(length: int, round_index: int, rng: np.random.Generator) -> list[int]:
    """A deployment episode whose number of interventions shrinks with the round."""
    classes = np.full(length, int(DataClass.ROBOT))
    for _ in range(int(rng.integers(0, max(1, 4 - round_index)))):
        start = int(rng.integers(length // 10, length - length // 5))
        classes[start : start + int(rng.integers(length // 20, length // 8))] = int(DataClass.INTV)
    return classes.tolist()


def build(root: Path, frames: int, copies: int, rounds: int, episode_length: int) -> Path:
    rng = np.random.default_rng(0)
    n_episodes = max(rounds, frames // copies // episode_length)
    round_of = [1 + i * rounds // n_episodes for i in range(n_episodes)]
    base = write_dataset(
        root / "base",
        [episode_classes(episode_length, r, rng) for r in round_of],
        rounds=round_of,
        success=[bool(rng.random() < 0.8) for _ in round_of],
    )
    return merge_rounds([base] * copies, root / "big") if copies > 1 else base


def timed_viz(root: Path, out: Path, rollout: bool) -> tuple[float, int, int]:
    cfg = VizConfig(dataset=DatasetRef(root=root), save=out, rollout=rollout)
    t0 = time.perf_counter()
    summary = visualize(cfg)
    return time.perf_counter() - t0, summary["episodes"], out.stat().st_size


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--frames", type=int, default=200_000)
    parser.add_argument("--copies", type=int, default=10)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--episode-length", type=int, default=250)
    parser.add_argument("--root", type=Path, default=None, help="keep the dataset here (default: temp dir)")
    parser.add_argument("--json", type=Path, default=Path("outputs/bench_viz.json"))
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        root = args.root or work / "data"
        if not (root / "big").exists() and not (root / "base").exists():
            build(root, args.frames, args.copies, args.rounds, args.episode_length)
        data = root / "big" if (root / "big").exists() else root / "base"
        n_frames = len(read_labels(data))
        full_s, episodes, full_bytes = timed_viz(data, work / "full.rrd", rollout=True)
        lean_s, _, lean_bytes = timed_viz(data, work / "timelines.rrd", rollout=False)
        t0 = time.perf_counter()
        save_timeline_figure(read_labels(data), work / "timelines.png")
        png_s = time.perf_counter() - t0
    result = {
        "frames": n_frames,
        "episodes": episodes,
        "viz_save_s": full_s,
        "viz_save_frames_per_s": n_frames / full_s,
        "rrd_mb": full_bytes / 2**20,
        "viz_save_no_rollout_s": lean_s,
        "rrd_no_rollout_mb": lean_bytes / 2**20,
        "png_s": png_s,
    }
    rows = [[k, round(v, 3) if isinstance(v, float) else v] for k, v in result.items()]
    print(format_table(["metric", "value"], rows))
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=2))
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
