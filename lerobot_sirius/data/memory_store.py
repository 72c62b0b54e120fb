"""The memory as a LeRobotDataset on disk: merge round datasets, and materialise a memory plan.

Both are thin wrappers over ``lerobot.datasets.dataset_tools`` (``merge_datasets`` is LeRobot's
aggregation; ``delete_episodes`` rewrites data, videos and episode metadata with new indices). They
add what Sirius needs on top: a clear error for a path that is not a dataset, the label check,
copying (rather than failing) when a plan evicts nothing, and one repair. LeRobot 0.4.4's aggregation
packs the episode metadata of a source into the destination's current file but records the
*source's* file indices shifted by an offset; a source whose episodes span several metadata files (as
our recorder writes them, one file per durably saved episode) then yields rows that point at files
that do not exist, and ``delete_episodes`` fails on them. ``merge_rounds`` points every metadata row
back at the file that holds it.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
from lerobot.datasets import dataset_tools
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_sirius.console import third_party_output
from lerobot_sirius.data.memory import MemoryConfig, MemoryPlan, plan_memory
from lerobot_sirius.data.round_dataset import (
    check_episode_files,
    check_label_features,
    load_info,
    read_episodes,
)
from lerobot_sirius.data.video import decoding_backend, keep_scheduling
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.references import local_repo_id


def open_dataset(root: str | Path, repo_id: str | None = None) -> LeRobotDataset:
    """Load a labelled dataset from disk (never from the hub), checking its ``class`` feature."""
    root = Path(root)
    check_label_features(load_info(root), root)
    check_episode_files(root)
    return LeRobotDataset(repo_id or local_repo_id(root), root=root, video_backend=decoding_backend())


def merge_rounds(roots: list[str | Path], output_root: str | Path, repo_id: str | None = None) -> Path:
    """Merge several round datasets (same features and fps) into one new dataset at ``output_root``."""
    output_root = Path(output_root)
    if not roots:
        raise SiriusDataError("no round datasets to merge")
    if output_root.exists():
        raise SiriusDataError(f"{output_root}: output already exists; choose another --output.root")
    datasets = [open_dataset(root) for root in roots]
    for other in roots[1:]:
        check_same_features(Path(roots[0]), Path(other))
    if len(datasets) == 1:
        shutil.copytree(datasets[0].root, output_root)
    else:
        with third_party_output("lerobot.datasets"):  # LeRobot draws a progress bar per pass
            repo = repo_id or local_repo_id(output_root)
            dataset_tools.merge_datasets(datasets, repo, output_dir=output_root)
        relocate_episode_metadata(output_root)
    return output_root


def feature_layout(root: Path) -> dict[str, tuple[str, tuple[int, ...]]]:
    """Each feature's dtype and shape: what LeRobot's merge needs to be the same in every source."""
    return {name: (spec["dtype"], tuple(spec["shape"])) for name, spec in load_info(root)["features"].items()}


def check_same_features(first: Path, other: Path) -> None:
    """One line naming both datasets and every feature that one lacks or stores differently."""
    a, b = feature_layout(first), feature_layout(other)
    if a == b:
        return
    parts = [f"only in {first}: {sorted(a.keys() - b.keys())}"] if a.keys() - b.keys() else []
    parts += [f"only in {other}: {sorted(b.keys() - a.keys())}"] if b.keys() - a.keys() else []
    changed = sorted(name for name in a.keys() & b.keys() if a[name] != b[name])
    parts += [f"stored differently: {', '.join(f'{n} {a[n]} vs {b[n]}' for n in changed)}"] if changed else []
    raise SiriusDataError(f"cannot merge {first} and {other}: their features differ ({'; '.join(parts)})")


def relocate_episode_metadata(root: Path) -> None:
    """Set each episode-metadata row's chunk/file index to the metadata file the row is stored in."""
    for path in sorted((root / "meta" / "episodes").glob("chunk-*/file-*.parquet")):
        chunk = int(path.parent.name.removeprefix("chunk-"))
        file = int(path.stem.removeprefix("file-"))
        table = pq.read_table(path)
        for name, value in (("meta/episodes/chunk_index", chunk), ("meta/episodes/file_index", file)):
            column = pa.array([value] * table.num_rows, type=table.schema.field(name).type)
            table = table.set_column(table.schema.get_field_index(name), name, column)
        pq.write_table(table, path)


def materialize(
    root: str | Path, plan: MemoryPlan, output_root: str | Path, repo_id: str | None = None
) -> Path:
    """Write the episodes kept by ``plan`` as a new dataset at ``output_root`` (episodes re-indexed)."""
    output_root = Path(output_root)
    if output_root.exists():
        raise SiriusDataError(f"{output_root}: output already exists; choose another --output.root")
    dataset = open_dataset(root)
    if not plan.evicted:
        shutil.copytree(dataset.root, output_root)
    else:
        with third_party_output("lerobot.datasets"), keep_scheduling():  # it re-encodes the kept videos
            dataset_tools.delete_episodes(
                dataset, plan.evicted, output_dir=output_root, repo_id=repo_id or local_repo_id(output_root)
            )
    return output_root


def update_memory(sources: list[str | Path], output_root: str | Path, cfg: MemoryConfig) -> MemoryPlan:
    """The memory after a round: the previous memory and the new round merged, evicted to capacity.

    This is how ``rounds`` keeps its memory from round to round: evicted episodes are gone for good,
    as in the paper. ``train --memory.*`` applies a plan to one dataset as a view instead (nothing is
    rewritten); both decide what stays with :func:`~lerobot_sirius.data.memory.plan_memory`.
    """
    output_root = Path(output_root)
    merged = output_root.with_name(output_root.name + ".merged")
    shutil.rmtree(merged, ignore_errors=True)
    merge_rounds(list(sources), merged)
    plan = plan_memory(read_episodes(merged), cfg)
    materialize(merged, plan, output_root)
    shutil.rmtree(merged)
    return plan
