"""Benchmark the record loop: per-step recording overhead and the achieved control rate.

Four sessions on robosuite Lift with the simulated operator, through ``lerobot_sirius.recording.record``:

- ``low_dim demos``: demonstrations, low-dim observations, loop not paced (as fast as it goes);
- ``low_dim deploy``: gated deployment of a randomly initialised ``bc_rnn`` (``cpu`` preset, the
  normalisation stats of the demos), loop not paced;
- ``low_dim demos + live view``: demonstrations with the rerun live view written to an ``.rrd`` file;
- ``2 cameras @ 20 Hz``: demonstrations with ``agentview`` and ``robot0_eye_in_hand`` at 84x84 stored as
  videos, loop paced at the dataset's 20 fps.

Overhead is everything in a step but the simulator (``robot``: observation and action) and the policy:
operator, frame building, ``add_frame`` and labels. ``record`` alone leaves out the operator too.

    python scripts/bench_record.py --json outputs/bench_record.json
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import torch
from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
from lerobot.policies.factory import make_pre_post_processors

from lerobot_sirius.compat import dataset_to_policy_features
from lerobot_sirius.envs.configuration_robosuite import RobosuiteEnvConfig
from lerobot_sirius.formatting import format_table
from lerobot_sirius.policies.bc_rnn.configuration_bc_rnn import BCRNNConfig
from lerobot_sirius.policies.bc_rnn.modeling_bc_rnn import BCRNNPolicy
from lerobot_sirius.recording import RecordConfig, record
from lerobot_sirius.recording.config import DisplayConfig, PolicyRef, RecordDatasetConfig
from lerobot_sirius.teleop.simulated import SimulatedOperatorConfig

CAMERAS = ["agentview", "robot0_eye_in_hand"]
OVERHEAD_TARGET_MS = 2.0
POLICY_INPUTS = ("observation.state", "observation.environment_state")


def session(
    root: Path, episodes: int, horizon: int, cameras: list[str], realtime: bool, policy=None, rrd=None
) -> dict:
    cfg = RecordConfig(
        env=RobosuiteEnvConfig(task="Lift", episode_length=horizon, cameras=cameras, render_mode=None),
        teleop=SimulatedOperatorConfig(task="Lift"),
        policy=PolicyRef(path=policy),
        dataset=RecordDatasetConfig(root=root, num_episodes=episodes),
        realtime=realtime,
        display=DisplayConfig(save=rrd),
    )
    return record(cfg)


def random_policy(demos: Path, out: Path) -> Path:
    """A randomly initialised bc_rnn (cpu preset) with the demos' normalisation stats, saved to ``out``."""
    meta = LeRobotDatasetMetadata("local/bench_demos", root=demos)
    features = dataset_to_policy_features(meta.features)
    config = BCRNNConfig(
        device="cpu",
        input_features={k: features[k] for k in POLICY_INPUTS},
        output_features={"action": features["action"]},
    )
    pre, post = make_pre_post_processors(config, dataset_stats=meta.stats)
    for part in (BCRNNPolicy(config), pre, post):
        part.save_pretrained(out)
    return out


def row(name: str, summary: dict) -> dict:
    ms = summary["step_ms"]
    overhead = ms["total"] - ms.get("robot", 0.0) - ms.get("policy", 0.0)
    return {
        "session": name,
        "steps": summary["steps"],
        "achieved_hz": round(summary["achieved_hz"], 1),
        "overruns": summary["overruns"],
        "robot_ms": round(ms.get("robot", 0.0), 2),
        "policy_ms": round(ms.get("policy", 0.0), 2),
        "operator_ms": round(ms.get("operator", 0.0), 2),
        "record_ms": round(ms.get("record", 0.0), 3),
        "overhead_ms": round(overhead, 2),
        "save_ms_per_episode": round(summary["save_ms_per_episode"], 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--horizon", type=int, default=100)
    parser.add_argument("--camera_episodes", type=int, default=2)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        demos = session(tmp / "demos", args.episodes, args.horizon, [], realtime=False)
        policy = random_policy(tmp / "demos", tmp / "policy")
        deploy = session(tmp / "deploy", args.episodes, args.horizon, [], realtime=False, policy=policy)
        viewed = session(tmp / "viewed", args.episodes, args.horizon, [], realtime=False, rrd=tmp / "v.rrd")
        cams = session(tmp / "cams", args.camera_episodes, args.horizon, CAMERAS, realtime=True)
    rows = [
        row("low_dim demos", demos),
        row("low_dim deploy", deploy),
        row("low_dim demos + live view", viewed),
        row("2 cameras @ 20 Hz", cams),
    ]
    print(format_table(list(rows[0]), [list(r.values()) for r in rows]))
    print(f"target: low-dim overhead < {OVERHEAD_TARGET_MS} ms per step")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"rows": rows, "overhead_target_ms": OVERHEAD_TARGET_MS}, indent=2))


if __name__ == "__main__":
    main()
