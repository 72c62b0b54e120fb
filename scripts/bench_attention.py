"""Gated attention against full attention: the same policy, seeds and predictor, two simulated operators.

Each mode records ``--episodes`` episodes with ``lerobot-sirius record`` (failed ones kept, so both
modes see exactly the seeds ``--seed .. --seed + episodes - 1``): the operator watching every frame
(``--teleop.attention=always``) and the operator that only looks when the robot asks for help
(``--teleop.attention=on_request``, ``--teleop.attention_frames``). Both run with the predictor, so
requests are counted in both. Printed per mode: team success (95 % Wilson CI), INTV ratio, the
operator's attention (frames watched per robot frame), help requests per episode, missed failures
(failed episodes the operator never stepped into) and wall time.

    python scripts/bench_attention.py --policy RUN/policies/policy_001/checkpoints/last/pretrained_model \\
        --risk RUN/risk/pretrained_model --task Lift --episode-length 200 --episodes 10 --seed 50000 \\
        --json outputs/bench_attention.json
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

import numpy as np

from lerobot_sirius.cli import main as cli
from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.data.round_dataset import read_labels
from lerobot_sirius.evaluation import wilson_interval
from lerobot_sirius.formatting import format_table

MODES = ("always", "on_request")


def gated_record_argv(args: argparse.Namespace, attention: str, root: Path) -> list[str]:
    """``lerobot-sirius record`` of ``args.episodes`` help-gated attempts (failed ones kept) into ``root``."""
    argv = [
        "record", "--env.type=robosuite", f"--env.task={args.task}",
        f"--env.episode_length={args.episode_length}", "--teleop.type=simulated",
        f"--teleop.attention={attention}", f"--teleop.attention_frames={args.attention_frames}",
        f"--policy.path={args.policy}", f"--risk.path={args.risk}", f"--dataset.root={root}",
        f"--dataset.num_episodes={args.episodes}", "--dataset.keep_failed=true", "--dataset.video=false",
        f"--seed={args.seed}",
    ]  # fmt: skip
    if args.threshold is not None:
        argv.append(f"--risk.threshold={args.threshold}")
    return argv


def run_record(argv: list[str], label: str) -> dict:
    """Run ``record`` in this process with its output captured; its JSON summary."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli(argv)
    if code != 0:
        raise SystemExit(f"record ({label}) failed: {err.getvalue()[-2000:]}")
    return json.loads(out.getvalue()[out.getvalue().index("{") :])


def record_mode(args: argparse.Namespace, mode: str, root: Path) -> dict:
    """One ``record`` session in ``mode``; its summary plus the INTV ratio of the recorded frames."""
    start = time.perf_counter()
    summary = run_record(gated_record_argv(args, mode, root), mode)
    labels = read_labels(root)
    attempts = summary["attempts"]
    n = summary["episodes_saved"]
    low, high = wilson_interval(summary["successes"], n)
    return {
        "mode": mode,
        "episodes": n,
        "team_success": summary["successes"] / n,
        "team_success_ci95": [low, high],
        "intv_ratio": float(np.mean(labels.data_class == DataClass.INTV)),
        "attention": attempts["attended_frames"] / attempts["attempted_frames"],
        "requests_per_episode": attempts["help_requests"] / n,
        "missed_failures": attempts["missed_failures"],
        "frames": attempts["attempted_frames"],
        "wall_s": time.perf_counter() - start,
    }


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
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=50_000)
    parser.add_argument("--attention-frames", type=int, default=40)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        rows = [record_mode(args, mode, Path(tmp) / mode) for mode in MODES]
    headers = ["attention mode", "episodes", "team success", "95% CI", "intv ratio", "attention",
               "requests/ep", "missed failures", "wall s"]  # fmt: skip
    body = [
        [r["mode"], r["episodes"], r["team_success"], "{:.2f}-{:.2f}".format(*r["team_success_ci95"]),
         r["intv_ratio"], r["attention"], r["requests_per_episode"], r["missed_failures"],
         f"{r['wall_s']:.0f}"]
        for r in rows
    ]  # fmt: skip
    print(format_table(headers, body))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        settings = {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}
        args.json.write_text(json.dumps({"settings": settings, "modes": rows}, indent=2))


if __name__ == "__main__":
    main()
