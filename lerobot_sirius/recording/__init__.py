"""Recording demonstrations and gated deployments into Sirius round datasets (``lerobot-sirius record``)."""

from lerobot_sirius.recording.config import RecordConfig
from lerobot_sirius.recording.dispatch import record

__all__ = ["RecordConfig", "record"]
