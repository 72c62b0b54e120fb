"""Help requests in a deployment: the robot calls its operator when the risk predictor fires.

Each frame the predictor scores the policy's observation; at or above the threshold the frame is a
request. The first frame of a request prints one terminal line with a bell (a person at a real arm
is called by it, or by the rerun viewer's marker), and every frame's flag is stored in the round
dataset as ``help_request``, so workload and attention can be measured afterwards.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.risk.model import RiskModel

BELL = "\a"


@dataclass
class PredictorChoice:
    """``--risk.path`` and ``--risk.threshold``: the predictor a deployment asks for help with (a
    risk-train ``pretrained_model``) and its firing threshold (default: the one it was saved with,
    chosen for its training run's target recall). ``record`` and ``rounds`` both extend it."""

    path: Path | None = None
    threshold: float | None = None

    # What may stand in for --risk.path, for the message when a threshold has no predictor.
    SOURCES: ClassVar[str] = "--risk.path=DIR (a risk-train pretrained_model)"

    def __post_init__(self) -> None:
        if self.threshold is not None and not self.enabled:
            raise SiriusDataError(f"--risk.threshold needs {self.SOURCES}")

    @property
    def enabled(self) -> bool:
        """Whether the deployment has a predictor to ask."""
        return self.path is not None


@dataclass
class HelpConfig(PredictorChoice):
    """``--risk.*`` of one ``record`` session."""

    # Store the help_request feature (false on every frame) even without a predictor, so that every
    # session of a run (demonstrations, rounds before a predictor exists) has the same features.
    flag: bool = False

    @property
    def stores_flag(self) -> bool:
        return self.enabled or self.flag


class HelpMonitor:
    """Scores frames and raises requests; counts the requests of the current episode."""

    def __init__(self, cfg: HelpConfig):
        self.model = RiskModel.from_pretrained(cfg.path)
        threshold = cfg.threshold if cfg.threshold is not None else self.model.config.threshold
        if threshold is None:
            raise SiriusDataError(f"--risk.path={cfg.path} stores no threshold; give --risk.threshold=t")
        self.threshold = float(threshold)
        self.requesting = self.onset = False
        self.requests = 0
        self.last_risk = 0.0
        self.context = self.model.context()

    def check_features(self, features: dict[str, dict]) -> None:
        """The predictor's inputs must be features the robot observes."""
        missing = [k for k in self.model.config.inputs if k not in features]
        if missing:
            raise SiriusDataError(
                f"--risk.path: the predictor reads {missing}, which this robot does not observe"
            )

    def reset(self) -> None:
        self.requesting = self.onset = False
        self.requests = 0
        self.context.reset()

    def step(self, observation: dict, attempt: int, frame: int) -> bool:
        """Whether this frame is a request; a new request is announced on the terminal with a bell."""
        self.last_risk = self.model.risk(observation, self.context, frame)
        fired = self.last_risk >= self.threshold
        self.onset = fired and not self.requesting
        if self.onset:
            self.requests += 1
            print(
                f"{BELL}help requested: attempt {attempt} frame {frame}, risk {self.last_risk:.2f} "
                f">= {self.threshold:.2f}",
                file=sys.stderr,
                flush=True,
            )
        self.requesting = fired
        return fired
