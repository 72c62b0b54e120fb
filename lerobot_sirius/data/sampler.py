"""Weighted sampling of training windows by data class (docs/architecture.md, "Weighting", "Sampling").

A sampling unit is a dataset item: the frame ``i`` a policy's window is anchored at, whose loss sees
the ``seq_length`` frames from ``i + window_start`` on (the policy's action offsets: ``0..9`` for
``bc_rnn``, ``0..99`` for ACT, ``-1..14`` for Diffusion; frames outside the episode are padding, as
LeRobot's ``*_is_pad`` masks say), so there is one unit per frame of the episodes kept by the memory.
Every unpadded timestep ``t`` of a window carries the weight ``w(c_t) = P*(c_t) / P(c_t)`` of its
frame's class; the window's weight mass is ``W(s) = sum_t w(c_t)``.

- ``loss`` mode (the reference code's way) draws windows uniformly and multiplies each timestep's
  loss by ``w(c_t)``.
- ``sampler`` mode draws window ``s`` with probability ``W(s) / sum W`` and multiplies each
  timestep's loss by ``w(c_t) * mean(W) / W(s)``. This is importance sampling of the loss mode: both
  put the same expected weight on every frame, so they have the same expected gradient, and the
  sampler mode spends its batches on the windows that carry weight. A window that starts on a
  zero-weight frame (PREINTV under ``sirius``) is still drawn when it reaches into an intervention,
  so intervention onsets are not under-sampled (drawing by the class of the first frame would be).

Frames of a leader-arm handover ramp (the ``handover`` column, docs/hardware.md) carry weight 0 in
both modes, like padding, and are left out of the class shares ``P(c)``: their actions are the ramp's.

Draws are inverse-CDF lookups in a table built once (O(N)), vectorised over a whole epoch. The draw
stream is a pure function of ``seed`` and the draw number, so a resumed run continues exactly where
the saved one stopped (``set_start``). Under several training processes (``accelerate``, ``torchrun``)
there is one global stream and process ``rank`` of ``world_size`` takes every ``world_size``-th draw
from position ``rank`` on: the processes see distinct draws that together are the one-process stream,
so the class shares over all of them follow the targets, and each process's batch is
``batch_size`` (LeRobot's convention: the global batch is ``batch_size x processes``).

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
from lerobot_sirius.data.weighting import ClassWeights, Mode, WeightingConfig, compute_weights, relabel
from lerobot_sirius.errors import SiriusDataError


class SiriusSampler(Sampler[int]):
    """Draws window starts of the kept episodes by weight mass; see the module docstring."""

    def __init__(
        self,
        labels: FrameLabels,
        weighting: WeightingConfig,
        *,
        seq_length: int = 1,
        window_start: int = 0,
        episodes: list[int] | np.ndarray | None = None,
        dataset_index: np.ndarray | None = None,
        num_samples: int | None = None,
        seed: int = 0,
        rank: int = 0,
        world_size: int = 1,
    ) -> None:
        if seq_length < 1:
            raise SiriusDataError(f"seq_length must be >= 1, got {seq_length}")
        weighting = weighting.resolved()
        labels = relabel(labels, weighting)
        # The labels training weighs (PREINTV re-derived, classes moved to ROBOT): the one relabelling
        # that every consumer of the run's classes uses (the sampler, and an offline-RL policy's rewards).
        self.labels = labels
        self.weighting = weighting
        self.mode = Mode(weighting.mode)
        self.seq_length = seq_length
        self.window_start = window_start
        self.seed = seed
        if not 0 <= rank < world_size:
            raise SiriusDataError(f"sampler rank {rank} is not within {world_size} processes")
        self.rank, self.world_size = rank, world_size
        keep = (
            np.ones(len(labels), dtype=bool) if episodes is None else np.isin(labels.episode_index, episodes)
        )
        if not keep.any():
            raise SiriusDataError("the sampler has no frames: no kept episode is in the dataset")
        kept = labels.select(keep)
        trainable = kept.trainable()
        if not trainable.any():
            raise SiriusDataError("nothing to learn from: every kept frame is a handover ramp")
        self.weights: ClassWeights = compute_weights(kept.trained_classes(), weighting)
        self._build_frame_tables(kept, np.where(trainable, kept.data_class, NUM_CLASSES))
        self._build_draw_table(kept, self._positions(kept.index, dataset_index))
        self.num_samples = int(num_samples if num_samples is not None else len(kept))
        self._epoch = 0
        self._offset = 0

    def _build_frame_tables(self, kept: FrameLabels, weighed_class: np.ndarray) -> None:
        """Class and episode end of every absolute frame index; each kept window's weight mass.

        ``weighed_class`` is each kept frame's class, or ``NUM_CLASSES`` (weight 0, like padding) for a
        frame training must not learn from (a handover ramp).
        """
        size = int(kept.index.max()) + 1
        self._class_of = np.full(size, NUM_CLASSES, dtype=np.int64)
        self._class_of[kept.index] = weighed_class
        ep = kept.episode_index
        starts = np.r_[0, np.flatnonzero(np.diff(ep)) + 1]
        ends = np.r_[starts[1:], ep.size]
        self._episode_start = np.zeros(size, dtype=np.int64)
        self._episode_start[kept.index] = np.repeat(kept.index[starts], ends - starts)
        self._episode_end = np.zeros(size, dtype=np.int64)
        self._episode_end[kept.index] = np.repeat(kept.index[ends - 1] + 1, ends - starts)
        self._class_weight = np.r_[self.weights.weight, 0.0]
        # W(s) from running sums of frame weights within each episode (rows are episode-contiguous).
        frame_weight = self._class_weight[weighed_class]
        running = np.r_[0.0, np.cumsum(frame_weight)]
        first = np.arange(len(kept)) + self.window_start
        lo = np.maximum(first, np.repeat(starts, ends - starts))
        hi = np.maximum(np.minimum(first + self.seq_length, np.repeat(ends, ends - starts)), lo)
        self._mass = np.zeros(size)
        self._mass[kept.index] = running[hi] - running[lo]
        self._mean_mass = float(self._mass[kept.index].mean())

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

    def _build_draw_table(self, kept: FrameLabels, positions: np.ndarray) -> None:
        """Cumulative draw probabilities of the kept windows: uniform (loss) or by weight mass (sampler)."""
        self._units = positions
        self._class_of_position = np.full(int(positions.max()) + 1, -1, dtype=np.int64)
        self._class_of_position[positions] = kept.data_class
        mass = np.ones(len(kept)) if self.mode is Mode.LOSS else self._mass[kept.index]
        if mass.sum() <= 0:
            raise SiriusDataError("every class present has weight 0: nothing can be sampled")
        self._cdf = np.cumsum(mass / mass.sum())
        self._cdf[-1] = 1.0

    def draw_probabilities(self) -> np.ndarray:
        """Probability of drawing each kept window (in frame order), for tests and diagnostics."""
        return np.diff(np.r_[0.0, self._cdf])

    def draw(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` unit positions drawn with ``rng`` (vectorised inverse-CDF lookups)."""
        pick = np.searchsorted(self._cdf, rng.random(n), side="right")
        return self._units[np.minimum(pick, self._units.size - 1)]

    def class_of_positions(self, positions: np.ndarray) -> np.ndarray:
        """Class codes of the first frames of the units at the given dataset positions."""
        return self._class_of_position[np.asarray(positions, dtype=np.int64)]

    def epoch_draws(self, epoch: int) -> np.ndarray:
        """This process's draws of one pass (``num_samples`` of them): its share of the global pass of
        ``num_samples * world_size`` draws, a pure function of ``seed`` and ``epoch``."""
        rng = np.random.default_rng([self.seed, epoch])
        return self.draw(self.num_samples * self.world_size, rng)[self.rank :: self.world_size]

    def set_start(self, draws_consumed: int) -> None:
        """Make the next iteration continue this process's stream after ``draws_consumed`` of its draws."""
        self._epoch, self._offset = divmod(int(draws_consumed), self.num_samples)

    def __iter__(self) -> Iterator[int]:
        draws = self.epoch_draws(self._epoch)[self._offset :]
        self._epoch += 1
        self._offset = 0
        yield from draws.tolist()

    def __len__(self) -> int:
        return self.num_samples

    def _window_classes(self, start: np.ndarray) -> np.ndarray:
        """(B, seq_length) classes of the windows of the units at absolute ``start`` (padding: 4)."""
        frames = start[:, None] + self.window_start + np.arange(self.seq_length)
        valid = (frames >= self._episode_start[start][:, None]) & (frames < self._episode_end[start][:, None])
        return np.where(valid, self._class_of[np.clip(frames, 0, self._class_of.size - 1)], NUM_CLASSES)

    def timestep_weights(self, index: torch.Tensor) -> torch.Tensor:
        """Loss weights (B, seq_length) of the windows starting at absolute frame ``index``.

        Loss mode: ``w(c_t)``. Sampler mode: ``w(c_t) * mean(W) / W(s)``. Padding gets 0.
        """
        start = index.detach().cpu().numpy().astype(np.int64).reshape(-1)
        weights = self._class_weight[self._window_classes(start)]
        if self.mode is Mode.SAMPLER:
            mass = self._mass[start][:, None]
            weights = np.divide(weights * self._mean_mass, mass, out=np.zeros_like(weights), where=mass > 0)
        return torch.as_tensor(weights, dtype=torch.float32)

    def class_mass(self, starts: np.ndarray) -> np.ndarray:
        """Loss-weight mass per class summed over the windows starting at absolute ``starts``."""
        start = np.asarray(starts, dtype=np.int64).reshape(-1)
        classes = self._window_classes(start)
        weights = self.timestep_weights(torch.from_numpy(start)).numpy()
        return np.bincount(classes.ravel(), weights=weights.ravel(), minlength=NUM_CLASSES + 1)[:NUM_CLASSES]

    def batch_class_shares(self, index: torch.Tensor) -> dict[str, float]:
        """Each class's share of the batch's loss-weight mass: what the loss actually sees (for logs)."""
        mass = self.class_mass(index.detach().cpu().numpy())
        total = mass.sum()
        shares = mass / total if total > 0 else mass
        return {name: float(share) for name, share in zip(CLASS_LABELS, shares, strict=True)}
