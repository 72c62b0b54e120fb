"""The round dataset of a recording session, written so that a crash loses at most one episode.

LeRobot keeps a dataset's parquet writers open across episodes (closing them writes the footers) and
buffers episode metadata until ``finalize()``; a process killed before that leaves files that cannot
be read. ``RoundWriter`` therefore seals the dataset after every saved episode: it finalizes, then
continues the next episode the way LeRobot resumes an existing dataset, into new data, metadata and
video files. An episode counts as saved once its metadata file is complete. LeRobot rewrites
``info.json`` in place at every save, so a kill can leave it empty; creating the dataset and each seal
therefore also write a copy, ``meta/info.sealed.json``, atomically. ``repair`` cleans up after a hard
kill (run by ``--resume``): ``info.json`` is read through ``load_info``, which restores it from that
copy when it cannot be read; repair drops files of an episode whose save did not finish, leftover
temporary images and video encodes, and brings ``info.json`` back in line with the saved episodes.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.utils import SuppressProgressBars

from lerobot_sirius.compat import DEFAULT_FEATURES, close_dataset, episode_buffer, open_for_append, reopen
from lerobot_sirius.data.keys import SUCCESS_FEATURE
from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.data.round_dataset import (
    SEALED_INFO,
    create_round_dataset,
    label_frame,
    load_info,
    save_episode,
    sirius_features,
)
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.recording.config import RecordDatasetConfig

EPISODE_META_GLOB = "meta/episodes/*/*.parquet"


class RoundWriter:
    """Adds labelled frames to one round dataset and saves each episode durably."""

    def __init__(
        self,
        dataset: LeRobotDataset,
        round_index: int,
        preintv_frames: int,
        created: bool,
        image_writer_threads: int = 0,
    ):
        self.dataset = dataset
        self.round_index = round_index
        self.preintv_frames = preintv_frames
        self.created = created
        self.image_writer_threads = image_writer_threads
        # The episode in progress as it was added, kept only where it may be diverted (``divert``).
        self.copy_frames = False
        self.copied: list[tuple[dict, DataClass]] = []

    @classmethod
    def open(
        cls, cfg: RecordDatasetConfig, features: dict[str, dict], robot_type: str, resume: bool
    ) -> RoundWriter:
        """Create the dataset, or with ``resume`` repair and reopen an existing one with the same features."""
        root = cfg.resolve_root()
        has_cameras = any(ft["dtype"] in ("video", "image") for ft in features.values())
        threads = cfg.image_writer_threads if has_cameras else 0
        if resume and load_info(root).get("total_episodes", 0) == 0:
            # A session killed before its first save leaves a dataset without episodes, which
            # LeRobot cannot reopen; nothing is in it, so it is started afresh.
            logging.warning("%s: no saved episode in it; starting the dataset afresh", root)
            shutil.rmtree(root)
            resume = False
        if not resume:
            dataset = create_round_dataset(
                cfg.repo_id, root, cfg.fps, features, robot_type=robot_type, use_videos=cfg.video,
                image_writer_threads=threads,
            )  # fmt: skip
            seal_info(root)
            return cls(dataset, cfg.round, cfg.preintv_frames, created=True, image_writer_threads=threads)
        cls.check_target(cfg, features, resume)
        for fixed in repair(root):
            logging.warning("%s: %s", root, fixed)
        dataset = open_for_append(cfg.repo_id, root, threads)
        return cls(dataset, cfg.round, cfg.preintv_frames, created=False, image_writer_threads=threads)

    @staticmethod
    def check_target(cfg: RecordDatasetConfig, features: dict[str, dict], resume: bool) -> None:
        """Before anything connects: refuse to overwrite, need a dataset to resume, match its features."""
        root = cfg.resolve_root()
        if not resume and root.exists():
            raise SiriusDataError(f"{root}: a dataset already exists there; pass --resume to append to it")
        if resume:
            info = load_info(root)
            if info["fps"] != cfg.fps:
                raise SiriusDataError(f"{root}: dataset has {info['fps']} fps but --dataset.fps={cfg.fps}")
            check_same_features(info["features"], sirius_features(features), root)

    @property
    def root(self) -> Path:
        return self.dataset.root

    @property
    def num_episodes(self) -> int:
        return self.dataset.meta.total_episodes

    @property
    def buffered_frames(self) -> int:
        buffer = episode_buffer(self.dataset)
        return 0 if buffer is None else int(buffer["size"])

    def add(self, frame: dict, data_class: DataClass) -> None:
        if self.copy_frames:  # copied first: LeRobot's add_frame takes entries out of the frame
            self.copied.append((dict(frame), data_class))
        self.dataset.add_frame(label_frame(frame, data_class, self.round_index))

    def divert(self, other: RoundWriter) -> int:
        """Save the episode in progress into ``other`` (as a failure) instead of here; returns its index
        there. Needs ``copy_frames``, set before the episode began."""
        for frame, data_class in self.copied:
            other.add(frame, data_class)
        other.mark_outcome(False)
        index = other.save()
        self.discard()
        return index

    def mark_outcome(self, success: bool) -> None:
        """Operator's verdict: success sets the last frame's ``next.success``, failure clears them all."""
        column = episode_buffer(self.dataset)[SUCCESS_FEATURE]
        if success:
            column[-1] = np.array([True])
        else:
            column[:] = [np.array([False])] * len(column)

    def discard(self) -> None:
        """Drop the episode in progress (re-record, interrupt)."""
        self.copied = []
        if self.buffered_frames:
            self.dataset.clear_episode_buffer()

    def save(self) -> int:
        """Relabel PREINTV, save the buffered episode, and seal the dataset; returns the episode index.

        Videos are encoded in this process: LeRobot's encoder worker processes would share the
        terminal's Ctrl-C and die in the middle of the save.
        """
        index = self.num_episodes
        self.copied = []
        with SuppressProgressBars():
            save_episode(self.dataset, self.preintv_frames, parallel_encoding=False)
        self._seal()
        return index

    def _seal(self) -> None:
        # LeRobot's resume path reads only the last episode's row (its file indices, its end index);
        # reloading all episode metadata with load_episodes after each episode costs O(episodes).
        self.dataset.finalize()
        reopen(self.dataset, last_episode_row(self.root), self.image_writer_threads)
        seal_info(self.root)

    def close(self) -> None:
        """Drop the episode in progress, close the files, and clean up after a save that failed.

        A dataset this session created and never saved an episode into is removed again, so that the
        next run can start afresh (an episode-less dataset could not be resumed).
        """
        self.discard()
        close_dataset(self.dataset)
        if self.created and self.num_episodes == 0:
            shutil.rmtree(self.root)
            return
        for fixed in repair(self.root):
            logging.warning("%s: %s", self.root, fixed)


def seal_info(root: Path) -> None:
    """Copy ``meta/info.json`` to ``SEALED_INFO`` atomically: at creation (a kill in the first save
    then finds a sealed dataset of no episode, which starts afresh) and after every saved episode."""
    info = root / "meta" / "info.json"
    partial = info.with_name(f".{SEALED_INFO}.partial")
    shutil.copyfile(info, partial)
    os.replace(partial, info.with_name(SEALED_INFO))


def killed_in_creation(root: Path) -> bool:
    """A dataset whose creation a kill cut short, so nothing was saved in it: no ``info.json``, or
    an unreadable one and no sealed copy (the writer seals the dataset as soon as it is created)."""
    info = root / "meta" / "info.json"
    if not info.is_file():
        return True
    if info.with_name(SEALED_INFO).is_file():
        return False
    try:
        json.loads(info.read_text())
    except (OSError, json.JSONDecodeError):
        return True
    return False


def last_episode_row(root: Path) -> dict:
    """The metadata row of the last saved episode (each episode has its own metadata file)."""
    table = pq.read_table(sorted(root.glob(EPISODE_META_GLOB))[-1])
    return table.slice(table.num_rows - 1).to_pylist()[0]


def comparable(features: dict[str, dict]) -> dict[str, tuple[str, tuple[int, ...]]]:
    """Feature name -> (dtype, shape), leaving out LeRobot's bookkeeping columns."""
    kept = {name: ft for name, ft in features.items() if name not in DEFAULT_FEATURES}
    return {name: (ft["dtype"], tuple(ft["shape"])) for name, ft in kept.items()}


def check_same_features(existing: dict[str, dict], wanted: dict[str, dict], root: Path) -> None:
    """Raise a one-line error naming every feature that differs between a dataset and this session."""
    have, want = comparable(existing), comparable(wanted)
    problems = [f"'{k}' missing from the dataset" for k in sorted(set(want) - set(have))]
    problems += [f"'{k}' not produced by this robot" for k in sorted(set(have) - set(want))]
    problems += [
        f"'{k}' is {have[k][0]} {have[k][1]} in the dataset but {want[k][0]} {want[k][1]} here"
        for k in sorted(set(have) & set(want))
        if have[k] != want[k]
    ]
    if problems:
        raise SiriusDataError(f"{root}: features do not match: " + "; ".join(problems))


def _readable_episode_tables(root: Path) -> tuple[list[pa.Table], list[Path]]:
    tables, broken = [], []
    for path in sorted(root.glob(EPISODE_META_GLOB)):
        try:
            tables.append(pq.read_table(path))
        except (OSError, pa.ArrowInvalid):
            broken.append(path)
    return tables, broken


def _referenced_files(episodes: pa.Table, info: dict) -> set[Path]:
    cols = episodes.to_pydict()
    files = {
        Path(info["data_path"].format(chunk_index=c, file_index=f))
        for c, f in zip(cols["data/chunk_index"], cols["data/file_index"], strict=True)
    }
    for key, ft in info["features"].items():
        if ft["dtype"] == "video":
            chunks, indices = cols[f"videos/{key}/chunk_index"], cols[f"videos/{key}/file_index"]
            files |= {
                Path(info["video_path"].format(video_key=key, chunk_index=c, file_index=f))
                for c, f in zip(chunks, indices, strict=True)
            }
    return files


def repair(root: str | Path) -> list[str]:
    """Bring a dataset left by a killed recording back to its saved episodes; returns what was fixed."""
    root = Path(root)
    info = load_info(root)
    fixed: list[str] = []
    images = root / "images"
    if images.exists():
        if any(path.is_file() for path in images.rglob("*")):
            fixed.append("removed temporary images of an unfinished episode")
        shutil.rmtree(images)  # LeRobot 0.7 leaves the empty folders of saved episodes
    for temp in sorted(root.glob(f"{tempfile.gettempprefix()}*")):
        if temp.is_dir():
            shutil.rmtree(temp)
            fixed.append(f"removed {temp.name}, a video being encoded when the save stopped")
    tables, broken = _readable_episode_tables(root)
    for path in broken:
        path.unlink()
        fixed.append(f"removed unreadable episode metadata {path.relative_to(root)}")
    episodes = pa.concat_tables(tables) if tables else None
    keep = _referenced_files(episodes, info) if episodes is not None else set()
    for pattern in ("data/*/*.parquet", "videos/*/*/*.mp4"):
        for path in sorted(root.glob(pattern)):
            if path.relative_to(root) not in keep:
                path.unlink()
                fixed.append(f"removed {path.relative_to(root)} of an episode whose save did not finish")
    total_episodes = 0 if episodes is None else episodes.num_rows
    total_frames = 0 if episodes is None else int(pc.sum(episodes.column("length")).as_py() or 0)
    if (info["total_episodes"], info["total_frames"]) != (total_episodes, total_frames):
        fixed.append(
            f"info.json said {info['total_episodes']} episodes / {info['total_frames']} frames, "
            f"the saved episodes have {total_episodes} / {total_frames}"
        )
        info.update(total_episodes=total_episodes, total_frames=total_frames)
        info["splits"] = {"train": f"0:{total_episodes}"}
        (root / "meta" / "info.json").write_text(json.dumps(info, indent=4))
    return fixed
