"""Weighted sampling of training windows by data class (docs/architecture.md, "Weighting" and "Sampling").

A sampling unit is the window of ``seq_length`` frames that starts at a frame (windows running past
the episode end are padded, as LeRobot's ``*_is_pad`` masks do), so there is one unit per frame of the
episodes kept by the memory. The unit's class is the class of its first frame.

- ``sampler`` mode draws units with probability proportional to w(class); timesteps whose class has
  weight 0 (PREINTV under the default ``sirius`` scheme) are masked out of the loss.
- ``loss`` mode draws units uniformly and weights each timestep's loss by w(class at that timestep).

Draws are two-stage, class first (four classes, cumulative table) then a uniform unit within it, so
each draw is O(1) after an O(N) setup. The draw stream is a pure function of ``seed`` and the draw
number, so a resumed run continues exactly where the saved one stopped (``set_start``).

Indices are positions valid for the dataset object the sampler serves: LeRobot 0.4.4's
``EpisodeAwareSampler`` yields absolute frame indices, which point at the wrong frames once a dataset
is loaded with an ``episodes`` subset; here absolute indices are mapped through ``dataset_index``.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import torch
from torch.utils.data import Sampler

from lerobot_sirius.data.frames import FrameLabels
from lerobot_sirius.data.labels import CLASS_LABELS, NUM_CLASSES
from lerobot_sirius.data.weighting import ClassWeights, Mode, WeightingConfig, compute_weights
from lerobot_sirius.errors import SiriusDataError


class SiriusSampler(Sampler[int]):
    """Draws window starts of the kept episodes by class weight; see the module docstring."""

    def __init__(
        self,
        labels: FrameLabels,
        weighting: WeightingConfig,
        *,
        seq_length: int = 1,
        episodes: list[int] | np.ndarray | None = None,
        dataset_index: np.ndarray | None = None,
        num_samples: int | None = None,
        seed: int = 0,
    ) -> None:
        if seq_length < 1:
            raise SiriusDataError(f"seq_length must be >= 1, got {seq_length}")
        if weighting.preintv_frames is not None:
            labels = labels.with_preintv(weighting.preintv_frames)
        self.weighting = weighting
        self.seq_length = seq_length
        self.seed = seed
        keep = (
            np.ones(len(labels), dtype=bool) if episodes is None else np.isin(labels.episode_index, episodes)
        )
        if not keep.any():
            raise SiriusDataError("the sampler has no frames: no kept episode is in the dataset")
        unit_class = labels.data_class[keep]
        self.weights: ClassWeights = compute_weights(unit_class, weighting)
        self._build_frame_tables(labels)
        positions = self._positions(labels.index[keep], dataset_index)
        self._build_draw_tables(positions, unit_class)
        self.num_samples = int(num_samples if num_samples is not None else keep.sum())
        self._epoch = 0
        self._offset = 0

    def _build_frame_tables(self, labels: FrameLabels) -> None:
        """Class and episode end of every absolute frame index, for per-timestep weights."""
        size = int(labels.index.max()) + 1
        self._class_of = np.full(size, -1, dtype=np.int64)
        self._class_of[labels.index] = labels.data_class
        ep = labels.episode_index
        starts = np.r_[0, np.flatnonzero(np.diff(ep)) + 1]
        ends = np.r_[starts[1:], ep.size]
        end_index = labels.index[ends - 1] + 1
        self._episode_end = np.zeros(size, dtype=np.int64)
        self._episode_end[labels.index] = np.repeat(end_index, ends - starts)
        mode = Mode(self.weighting.mode)
        w = self.weights.weight
        table = w if mode is Mode.LOSS else (w > 0).astype(np.float64)
        self._timestep_table = torch.as_tensor(np.r_[table, 0.0], dtype=torch.float32)

    @staticmethod
    def _positions(absolute: np.ndarray, dataset_index: np.ndarray | None) -> np.ndarray:
        """Positions in the dataset object of the given absolute frame indices."""
        if dataset_index is None:
            return absolute.astype(np.int64)
        dataset_index = np.asarray(dataset_index, dtype=np.int64)
        lookup = np.full(max(int(dataset_index.max()), int(absolute.max())) + 1, -1, dtype=np.int64)
        lookup[dataset_index] = np.arange(dataset_index.size)
        positions = lookup[absolute]
        if (positions < 0).any():
            missing = int(absolute[np.argmax(positions < 0)])
            raise SiriusDataError(f"frame index {missing} of a kept episode is not loaded in the dataset")
        return positions

    def _build_draw_tables(self, positions: np.ndarray, unit_class: np.ndarray) -> None:
        """Units grouped by class, with the cumulative class probabilities of the draw's first stage."""
        order = np.argsort(unit_class, kind="stable")
        self._units = positions[order]
        self._class_of_position = np.full(int(positions.max()) + 1, -1, dtype=np.int64)
        self._class_of_position[positions] = unit_class
        counts = np.bincount(unit_class, minlength=NUM_CLASSES)
        self._class_start = np.r_[0, np.cumsum(counts)[:-1]]
        self._class_count = counts
        if Mode(self.weighting.mode) is Mode.LOSS:
            mass = counts.astype(np.float64)
        else:
            mass = counts * self.weights.weight
        if mass.sum() <= 0:
            raise SiriusDataError("every class present has weight 0: nothing can be sampled")
        self._class_cdf = np.cumsum(mass / mass.sum())
        self._class_cdf[-1] = 1.0

    def draw(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` unit positions drawn with ``rng`` (vectorised, O(1) per draw)."""
        cls = np.searchsorted(self._class_cdf, rng.random(n), side="right")
        cls = np.minimum(cls, NUM_CLASSES - 1)
        within = (rng.random(n) * self._class_count[cls]).astype(np.int64)
        return self._units[self._class_start[cls] + within]

    def class_of_positions(self, positions: np.ndarray) -> np.ndarray:
        """Class codes of the units at the given dataset positions (as yielded by the sampler)."""
        return self._class_of_position[np.asarray(positions, dtype=np.int64)]

    def epoch_draws(self, epoch: int) -> np.ndarray:
        """All draws of one pass (``num_samples`` of them), a pure function of ``seed`` and ``epoch``."""
        return self.draw(self.num_samples, np.random.default_rng([self.seed, epoch]))

    def set_start(self, draws_consumed: int) -> None:
        """Make the next iteration continue the stream at draw number ``draws_consumed``."""
        self._epoch, self._offset = divmod(int(draws_consumed), self.num_samples)

    def __iter__(self) -> Iterator[int]:
        draws = self.epoch_draws(self._epoch)[self._offset :]
        self._epoch += 1
        self._offset = 0
        yield from draws.tolist()

    def __len__(self) -> int:
        return self.num_samples

    def timestep_weights(self, index: torch.Tensor) -> torch.Tensor:
        """Loss weights (B, seq_length) of the windows starting at absolute frame ``index``.

        Loss mode: w(class at t). Sampler mode: 1 where w(class at t) > 0, else 0. Timesteps past the
        episode end (padding) get 0.
        """
        start = index.detach().cpu().numpy().astype(np.int64).reshape(-1)
        frames = start[:, None] + np.arange(self.seq_length)
        valid = frames < self._episode_end[start][:, None]
        cls = np.where(valid, self._class_of[np.minimum(frames, self._class_of.size - 1)], NUM_CLASSES)
        return self._timestep_table[torch.from_numpy(cls)]

    def batch_class_shares(self, index: torch.Tensor) -> dict[str, float]:
        """Share of each class among the window starts of a batch (for training logs)."""
        cls = self._class_of[index.detach().cpu().numpy().astype(np.int64).reshape(-1)]
        counts = np.bincount(cls, minlength=NUM_CLASSES)
        return {name: float(c) / max(cls.size, 1) for name, c in zip(CLASS_LABELS, counts, strict=True)}
