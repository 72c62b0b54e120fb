"""What IQL's actor weights do to each data class: the advantage weights of a finished IQL run.

For each policy ``pi_k`` of an ``iql`` rounds run (``<run>/policies/policy_00k``, its last checkpoint)
and the memory it was trained on (``<run>/memory/round_00{k-1}``), computes on every frame of that
memory what IQL's actor loss multiplies ``log pi(a | s)`` by: ``min(exp(beta * (Q'(s, a) - V(s))),
max_weight)``, with the checkpoint's target Qs and V. Prints, per policy, the range of V, the spread
of the advantage, the largest weight and the share of frames at the clip, the effective sample size
of the weights over the number of frames, and per class its share of the frames against its share of
the total weight (the two are equal when the weights do not tell the classes apart).
docs/results.md, "Why IQL fell behind", reads it.

    python scripts/iql_weights.py outputs/study/study_cpu_converged/runs/iql_seed_0 \\
        --json outputs/iql_weights_seed_0.json

The run folder is the study's output (``study`` keeps checkpoints and memories there; its archive
does not carry them).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import torch
from lerobot.policies.factory import make_pre_post_processors
from lerobot.utils.constants import ACTION, PRETRAINED_MODEL_DIR

from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.data.round_dataset import read_columns, read_labels
from lerobot_sirius.formatting import format_table
from lerobot_sirius.policies.iql.modeling_iql import IQLPolicy


def frame_weights(
    policy: IQLPolicy, checkpoint: Path, memory: Path
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """V, the advantage Q' - V and the actor's weight of every frame of ``memory``, in ``index`` order."""
    if policy.image_keys:
        raise SystemExit(f"{checkpoint}: only low-dim IQL policies are supported (it has cameras)")
    keys = [*policy.low_dim_keys, ACTION]
    pre, _ = make_pre_post_processors(policy.config, pretrained_path=str(checkpoint))
    columns = read_columns(memory, keys)
    batch = pre({k: torch.from_numpy(np.stack(columns[k]).astype(np.float32)) for k in keys})
    with torch.no_grad():
        state = policy.encode(batch)
        v = policy.v(state).squeeze(-1)
        advantage = policy.q_values(policy.q_target, state, batch[ACTION]) - v
        weight = policy.actor_weight(advantage)
    return v.numpy(), advantage.numpy(), weight.numpy()


def policy_row(run: Path, k: int) -> dict:
    """The weight summary of ``pi_k`` on the memory it was trained on."""
    checkpoint = run / "policies" / f"policy_{k:03d}" / "checkpoints" / "last" / PRETRAINED_MODEL_DIR
    memory = run / "memory" / f"round_{k - 1:03d}"
    policy = IQLPolicy.from_pretrained(str(checkpoint)).eval()
    v, advantage, weight = frame_weights(policy, checkpoint, memory)
    labels = read_labels(memory)
    classes = {}
    for data_class in DataClass:
        mask = labels.data_class == data_class
        if mask.any():
            classes[data_class.name.lower()] = {
                "frames": int(mask.sum()),
                "frame_share": float(mask.mean()),
                "weight_share": float(weight[mask].sum() / weight.sum()),
                "median_advantage": float(np.median(advantage[mask])),
            }
    return {
        "policy": f"pi_{k}",
        "memory": str(memory),
        "frames": int(weight.size),
        "v_min": float(v.min()),
        "v_median": float(np.median(v)),
        "v_max": float(v.max()),
        "advantage_p5": float(np.percentile(advantage, 5)),
        "advantage_median": float(np.median(advantage)),
        "advantage_p95": float(np.percentile(advantage, 95)),
        "weight_max": float(weight.max()),
        "clipped_share": float(np.mean(weight >= policy.config.max_weight)),
        "ess_over_n": float(weight.sum() ** 2 / np.square(weight).sum() / weight.size),
        "classes": classes,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="an iql rounds run folder (a study's runs/iql_seed_N)")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    torch.set_num_threads(1)
    policies = sorted((args.run / "policies").glob("policy_*"))
    if not policies:
        raise SystemExit(f"{args.run}: no policies/policy_* folders (is it a rounds run?)")
    rows = [policy_row(args.run, int(p.name.split("_")[1])) for p in policies]
    headers = ["policy", "frames", "V median", "V max", "A p5", "A median", "A p95", "w max", "clipped",
               "ESS/N"]  # fmt: skip
    keys = ["frames", "v_median", "v_max", "advantage_p5", "advantage_median", "advantage_p95",
            "weight_max", "clipped_share", "ess_over_n"]  # fmt: skip
    print(format_table(headers, [[r["policy"], *(r[k] for k in keys)] for r in rows], digits=2))
    print()
    shares = [[r["policy"], name, c["frames"], c["frame_share"], c["weight_share"], c["median_advantage"]]
              for r in rows for name, c in r["classes"].items()]  # fmt: skip
    print(format_table(["policy", "class", "frames", "frame share", "weight share", "A median"], shares))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"run": str(args.run), "policies": rows}, indent=2))


if __name__ == "__main__":
    main()
