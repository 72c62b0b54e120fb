"""Benchmark ``bc_rnn`` training and run-time inference on this machine.

For each preset (``cpu``, ``paper``) and input kind (low-dim state; state plus two 84x84 cameras
stored as videos, as recordings are), it runs ``lerobot_sirius.training.train`` for a few dozen steps
and reads ``train_log.jsonl``: frames per second (window timesteps, batch x seq_length, per second
of step time), and the share of step time spent waiting for data (loading, collation,
preprocessing, loss weights). The first log window is warm-up and is left out. Then it times
``select_action`` (with the pre- and postprocessors, as a control loop calls it) on the checkpoint.

    python scripts/bench_train.py --json outputs/bench_train.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from lerobot.policies.factory import make_pre_post_processors

from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.data.round_dataset import create_round_dataset, label_frame, save_episode
from lerobot_sirius.formatting import format_table
from lerobot_sirius.policies.bc_rnn.configuration_bc_rnn import BCRNNConfig
from lerobot_sirius.policies.bc_rnn.modeling_bc_rnn import BCRNNPolicy
from lerobot_sirius.training import TRAIN_LOG_NAME, TrainConfig, TrainDatasetConfig, train

STATE_DIM, ENV_DIM, ACTION_DIM, IMAGE = 9, 14, 7, (84, 84, 3)
CAMERAS = ("observation.images.agentview", "observation.images.robot0_eye_in_hand")
TARGETS = {
    ("cpu", "low_dim"): {"data_wait": 0.10, "latency_ms": 10.0},
    ("cpu", "images"): {"latency_ms": 40.0},
}


def build(root: Path, cameras: bool, episodes: int, length: int) -> Path:
    """A deployment-like round dataset (ROBOT with one INTV segment per episode)."""
    features = {
        "observation.state": {"dtype": "float32", "shape": (STATE_DIM,), "names": None},
        "observation.environment_state": {"dtype": "float32", "shape": (ENV_DIM,), "names": None},
        "action": {"dtype": "float32", "shape": (ACTION_DIM,), "names": None},
    }
    if cameras:
        features.update(
            {k: {"dtype": "video", "shape": IMAGE, "names": ["height", "width", "channels"]} for k in CAMERAS}
        )
    dataset = create_round_dataset("local/bench", root, 20, features, use_videos=cameras)
    rng = np.random.default_rng(0)
    for _ in range(episodes):
        start = int(rng.integers(length // 4, length // 2))
        for t in range(length):
            frame = {
                "observation.state": rng.standard_normal(STATE_DIM).astype(np.float32),
                "observation.environment_state": rng.standard_normal(ENV_DIM).astype(np.float32),
                "action": rng.uniform(-1, 1, ACTION_DIM).astype(np.float32),
                "task": "bench",
            }
            for k in CAMERAS if cameras else ():
                frame[k] = rng.integers(0, 256, IMAGE, dtype=np.uint8)
            intv = start <= t < start + length // 5
            dataset.add_frame(label_frame(frame, DataClass.INTV if intv else DataClass.ROBOT, 1))
        save_episode(dataset)
    dataset.finalize()
    return root


def latency_ms(pretrained: Path, cameras: bool, calls: int) -> list[float]:
    """Wall time of pre + select_action + post per call, after 5 warm-up calls."""
    policy = BCRNNPolicy.from_pretrained(pretrained)
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(pretrained))
    obs = {"observation.state": torch.randn(STATE_DIM), "observation.environment_state": torch.randn(ENV_DIM)}
    if cameras:
        obs.update({k: torch.rand(3, IMAGE[0], IMAGE[1]) for k in CAMERAS})
    policy.reset()
    times = []
    for i in range(calls + 5):
        t0 = time.perf_counter()
        post(policy.select_action(pre(dict(obs))))
        if i >= 5:
            times.append((time.perf_counter() - t0) * 1e3)
    return times


def run(
    root: Path, out: Path, preset: str, cameras: bool, steps: int, warmup: int, batch: int, calls: int
) -> dict:
    cfg = TrainConfig(
        dataset=TrainDatasetConfig(root=root),
        policy=BCRNNConfig(preset=preset, device="cpu", push_to_hub=False),
        output_dir=out,
        steps=steps,
        batch_size=batch,
        log_freq=warmup,
        save_freq=steps,
    )
    pretrained = train(cfg)
    records = [json.loads(line) for line in (out / TRAIN_LOG_NAME).read_text().splitlines()][1:]
    update = statistics.fmean(r["update_s"] for r in records)
    data = statistics.fmean(r["dataloading_s"] for r in records)
    seq = cfg.policy.seq_length
    lat = latency_ms(pretrained, cameras, calls)
    return {
        "preset": preset,
        "inputs": "images" if cameras else "low_dim",
        "batch": batch,
        "timed_steps": len(records) * warmup,
        "step_s": update + data,
        "frames_per_s": batch * seq / (update + data),
        "windows_per_s": batch / (update + data),
        "data_wait": data / (update + data),
        "latency_ms": statistics.median(lat),
        "latency_p95_ms": float(np.percentile(lat, 95)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    parser.add_argument("--batch", type=int, default=16, help="batch size (the paper's: 16)")
    parser.add_argument("--calls", type=int, default=50, help="select_action calls timed per configuration")
    parser.add_argument("--inputs", choices=["all", "low_dim", "images"], default="all")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    # (preset, cameras, steps, log/warm-up window)
    plan = [("cpu", False, 60, 10), ("paper", False, 24, 4), ("cpu", True, 9, 3), ("paper", True, 6, 2)]
    plan = [p for p in plan if args.inputs == "all" or (args.inputs == "images") == p[1]]
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        sizes = {False: (20, 100), True: (8, 50)}
        roots = {cams: build(tmp / f"data_{cams}", cams, *sizes[cams]) for cams in {p[1] for p in plan}}
        for preset, cameras, steps, warmup in plan:
            out = tmp / f"run_{preset}_{cameras}"
            results.append(run(roots[cameras], out, preset, cameras, steps, warmup, args.batch, args.calls))
    rows = []
    for r in results:
        target = TARGETS.get((r["preset"], r["inputs"]), {})
        rows.append(
            [
                r["preset"],
                r["inputs"],
                r["timed_steps"],
                r["step_s"],
                r["frames_per_s"],
                r["windows_per_s"],
                f"{100 * r['data_wait']:.1f} %"
                + (f" (< {100 * target['data_wait']:.0f} %)" if "data_wait" in target else ""),
                f"{r['latency_ms']:.2f}"
                + (f" (< {target['latency_ms']:.0f})" if "latency_ms" in target else ""),
                r["latency_p95_ms"],
            ]
        )
    headers = [
        "preset",
        "inputs",
        "steps",
        "step s",
        "frames/s",
        "windows/s",
        "data wait",
        "select_action ms",
        "p95 ms",
    ]
    print(f"batch {args.batch}, seq_length 10, torch threads {args.threads}\n")
    print(format_table(headers, rows, digits=2))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(
            json.dumps({"threads": args.threads, "batch": args.batch, "results": results}, indent=2)
        )


if __name__ == "__main__":
    main()
