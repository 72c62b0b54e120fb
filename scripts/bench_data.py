"""Benchmark the data core on a large synthetic dataset: sampler setup, draws per second, ``stats`` time.

The dataset is a real LeRobotDataset: a base block of episodes written through LeRobot, then copied
``--copies`` times with LeRobot's aggregation (writing a million frames frame by frame would take
minutes and measure LeRobot's writer, not us).

    python scripts/bench_data.py --frames 1000000 --json outputs/bench_data.json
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
from lerobot_sirius.data.sampler import SiriusSampler
from lerobot_sirius.data.stats import StatsConfig, compute_stats
from lerobot_sirius.data.weighting import WeightingConfig
from lerobot_sirius.formatting import format_table
from lerobot_sirius.references import DatasetRef
from lerobot_sirius.testing.datasets import write_dataset

TARGETS = {"sampler_setup_s": ("<", 1.0), "draws_per_s": (">", 1_000_000), "stats_s": ("<", 5.0)}


def episode_classes(length: int, rng: np.random.Generator) -> list[int]:
    """A deployment episode with one or two interventions."""
    classes = np.full(length, int(DataClass.ROBOT))
    for _ in range(rng.integers(1, 3)):
        start = int(rng.integers(length // 10, length - length // 5))
        classes[start : start + int(rng.integers(length // 20, length // 8))] = int(DataClass.INTV)
    return classes.tolist()


def build(root: Path, frames: int, copies: int, episode_length: int) -> Path:
    rng = np.random.default_rng(0)
    per_copy = frames // copies
    n_episodes = max(1, per_copy // episode_length)
    base = write_dataset(
        root / "base",
        [episode_classes(episode_length, rng) for _ in range(n_episodes)],
        rounds=[1] * n_episodes,
    )
    return merge_rounds([base] * copies, root / "big")


def measure(root: Path, draws: int) -> dict:
    t0 = time.perf_counter()
    labels = read_labels(root)
    read_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    sampler = SiriusSampler(labels, WeightingConfig(), seq_length=10, num_samples=draws)
    setup_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    sampler.epoch_draws(0)
    draw_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    consumed = sum(1 for _ in sampler)
    iter_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    compute_stats(StatsConfig(dataset=DatasetRef(root=root)))
    stats_s = time.perf_counter() - t0
    return {
        "frames": len(labels),
        "read_labels_s": read_s,
        "sampler_setup_s": setup_s,
        "draws_per_s": draws / draw_s,
        "iterated_draws_per_s": consumed / iter_s,
        "stats_s": stats_s,
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--frames", type=int, default=1_000_000)
    parser.add_argument("--copies", type=int, default=20)
    parser.add_argument("--episode-length", type=int, default=500)
    parser.add_argument("--draws", type=int, default=2_000_000)
    parser.add_argument("--root", type=Path, default=None, help="reuse or keep the dataset here")
    parser.add_argument("--json", type=Path, default=Path("outputs/bench_data.json"))
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = args.root or Path(tmp)
        big = (
            root / "big"
            if (root / "big").exists()
            else build(root, args.frames, args.copies, args.episode_length)
        )
        result = measure(big, args.draws)
    rows = []
    for key, value in result.items():
        target = TARGETS.get(key)
        ok = (
            ""
            if target is None
            else ("yes" if (value < target[1] if target[0] == "<" else value > target[1]) else "NO")
        )
        rows.append([key, value, "" if target is None else f"{target[0]} {target[1]:g}", ok])
    print(format_table(["metric", "measured", "target", "met"], rows))
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=2))
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
