"""Run under ``torchrun``: build one training run as ``lerobot-sirius train`` does and record, per
process, the window indices of its first batches (tests/test_distributed.py reads them)."""

import json
import sys
from pathlib import Path

from accelerate import PartialState

from lerobot_sirius.policies.bc_rnn.configuration_bc_rnn import BCRNNConfig
from lerobot_sirius.training import TrainConfig, TrainDatasetConfig, setup


def main(root: str, out: str, steps: int, batch_size: int, resume: bool, dump: str) -> None:
    policy = None if resume else BCRNNConfig(device="cpu", rnn_hidden_dim=8, rnn_num_layers=1)
    cfg = TrainConfig(
        dataset=TrainDatasetConfig(root=Path(root)),
        policy=policy,
        output_dir=Path(out),
        steps=100,
        batch_size=batch_size,
        resume=resume,
    )
    run, _, _ = setup(cfg)
    batches = iter(run.loader)
    indices = [next(batches)["index"].tolist() for _ in range(steps)]
    rank = PartialState().process_index
    Path(dump, f"rank{rank}.json").write_text(json.dumps({"step": run.step, "indices": indices}))


if __name__ == "__main__":
    root, out, steps, batch_size, resume, dump = sys.argv[1:]
    main(root, out, int(steps), int(batch_size), resume == "true", dump)
