"""The risk predictor: a small MLP from low-dim observations to the log-odds of an intervention soon.

It is saved the way LeRobot saves a policy (a folder with ``config.json`` and ``model.safetensors``)
so that ``lerobot-sirius push --policy.path=...`` and ``pull`` move it like any ``pretrained_model``.
The input normalisation (mean and standard deviation of the training frames) is part of the weights,
so a loaded model takes raw observations.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, save_file
from torch import nn

from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.risk.context import FrameContext

MODEL_TYPE = "sirius_risk"
CONFIG_FILE = "config.json"
WEIGHTS_FILE = "model.safetensors"
# Smallest standard deviation of an input (a constant input is not divided by zero).
MIN_STD = 1e-6


@dataclass
class RiskModelConfig:
    """What the model reads and predicts; ``threshold`` is the training run's choice for its target recall."""

    inputs: list[str]
    dims: list[int]
    horizon: int
    hidden_dims: list[int] = field(default_factory=lambda: [256, 256])
    threshold: float | None = None
    type: str = MODEL_TYPE
    # Frames it reads, this one and those before it, and whether it reads the elapsed frames
    # (risk/context.py); a model saved before these existed reads one frame.
    history: int = 1
    elapsed: bool = False

    @property
    def width(self) -> int:
        return sum(self.dims) * self.history + int(self.elapsed)


class RiskModel(nn.Module):
    """Normalise, then an MLP with one output logit."""

    def __init__(self, config: RiskModelConfig):
        super().__init__()
        self.config = config
        width = config.width
        self.register_buffer("mean", torch.zeros(width))
        self.register_buffer("std", torch.ones(width))
        layers: list[nn.Module] = []
        for hidden in config.hidden_dims:
            layers += [nn.Linear(width, hidden), nn.ReLU()]
            width = hidden
        self.net = nn.Sequential(*layers, nn.Linear(width, 1))

    def set_normalization(self, inputs: np.ndarray) -> None:
        """Take the mean and standard deviation of the training inputs."""
        x = torch.as_tensor(inputs, dtype=torch.float32)
        self.mean.copy_(x.mean(0))
        self.std.copy_(x.std(0).clamp_min(MIN_STD))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net((x - self.mean) / self.std).squeeze(-1)

    @torch.no_grad()
    def predict(self, inputs: np.ndarray) -> np.ndarray:
        """Probabilities of an intervention within the horizon, one per row of ``inputs``."""
        self.eval()
        return torch.sigmoid(self(torch.as_tensor(inputs, dtype=torch.float32))).numpy()

    def observation_row(self, observation: dict) -> np.ndarray:
        """The model's inputs of one frame given as ``{feature: vector}`` (the record loop's frame)."""
        return np.concatenate(
            [np.asarray(observation[k], dtype=np.float32).reshape(-1) for k in self.config.inputs]
        )

    def risk(self, observation: dict, context: FrameContext | None = None, frame: int = 0) -> float:
        """The probability for one frame; a model that reads earlier frames or the elapsed time needs
        the attempt's ``context`` and the frame's index in the attempt."""
        row = self.observation_row(observation)
        if context is not None:
            row = context.row(row, frame)
        elif self.config.history > 1 or self.config.elapsed:
            raise SiriusDataError("this risk predictor reads earlier frames: score it with a FrameContext")
        return float(self.predict(row[None])[0])

    def context(self) -> FrameContext:
        """An empty context for one attempt, as this model reads it."""
        return FrameContext(self.config.history, self.config.elapsed)

    def save_pretrained(self, path: str | Path) -> Path:
        path = Path(path)
        path.mkdir(parents=True, exist_ok=True)
        (path / CONFIG_FILE).write_text(json.dumps(asdict(self.config), indent=2))
        save_file({k: v.contiguous() for k, v in self.state_dict().items()}, str(path / WEIGHTS_FILE))
        return path

    @classmethod
    def from_pretrained(cls, path: str | Path, flag: str = "--risk.path") -> RiskModel:
        path = Path(path)
        config_path = path / CONFIG_FILE
        if not config_path.is_file() or not (path / WEIGHTS_FILE).is_file():
            raise SiriusDataError(
                f"{flag}={path}: not a risk predictor folder (needs {CONFIG_FILE}, {WEIGHTS_FILE})"
            )
        raw = json.loads(config_path.read_text())
        if raw.get("type") != MODEL_TYPE:
            raise SiriusDataError(f"{flag}={path}: config type {raw.get('type')!r} is not {MODEL_TYPE!r}")
        model = cls(RiskModelConfig(**raw))
        model.load_state_dict(load_file(str(path / WEIGHTS_FILE)))
        model.eval()
        return model
