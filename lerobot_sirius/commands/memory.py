"""``lerobot-sirius memory``: plan episode eviction to a capacity, and optionally write the kept episodes."""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import draccus

from lerobot_sirius.data.memory import MemoryConfig, MemoryPlan, plan_memory
from lerobot_sirius.data.memory_store import materialize
from lerobot_sirius.data.round_dataset import read_episodes
from lerobot_sirius.formatting import format_table
from lerobot_sirius.references import DatasetRef, OutputRef


@dataclass
class MemoryCommandConfig:
    dataset: DatasetRef = field(default_factory=DatasetRef)
    memory: MemoryConfig = field(default_factory=MemoryConfig)
    # With --output.root, the kept episodes are written there as a new dataset.
    output: OutputRef = field(default_factory=OutputRef)
    json: bool = False


def render(plan: MemoryPlan, rounds: dict[int, int], lengths: dict[int, int], demos: set[int]) -> str:
    """One row per episode: round, frames, score, demo flag, kept or evicted."""
    evicted = set(plan.evicted)
    rows = [
        [
            ep,
            rounds[ep],
            lengths[ep],
            plan.scores[ep],
            "yes" if ep in demos else "",
            "evicted" if ep in evicted else "kept",
        ]
        for ep in sorted(plan.scores)
    ]
    head = (
        f"strategy={plan.strategy} capacity={plan.capacity}: keep {len(plan.kept)}, "
        f"evict {len(plan.evicted)} of {len(plan.scores)} episodes"
    )
    return head + "\n\n" + format_table(["episode", "round", "frames", "score", "demo", "plan"], rows)


def main(argv: list[str]) -> int:
    cfg = draccus.parse(config_class=MemoryCommandConfig, args=argv)
    root = cfg.dataset.resolve_root()
    episodes = read_episodes(root)
    plan = plan_memory(episodes, cfg.memory)
    written = None
    if cfg.output.root is not None:
        written = materialize(root, plan, cfg.output.root, cfg.output.repo_id)
    if cfg.json:
        print(json.dumps({**plan.as_dict(), "output": None if written is None else str(written)}))
        return 0
    index = episodes.episode_index.tolist()
    print(
        render(
            plan,
            rounds=dict(zip(index, episodes.round.tolist(), strict=True)),
            lengths=dict(zip(index, episodes.length.tolist(), strict=True)),
            demos={i for i, d in zip(index, episodes.is_demo.tolist(), strict=True) if d},
        )
    )
    if written is not None:
        print(f"\nwrote {len(plan.kept)} episodes to {written}")
    return 0
