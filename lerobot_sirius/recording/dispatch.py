"""Which recorder runs a session: one robot in this process, several attempt workers in parallel, or a
simulated fleet on one clock. The three build on ``loop.py``'s session and never on each other's
entry point, so this is the only module that knows all three (docs/architecture.md, "Recording")."""

from __future__ import annotations

from lerobot_sirius.recording.config import RecordConfig
from lerobot_sirius.recording.fleet import record_fleet
from lerobot_sirius.recording.loop import open_session, record_episodes
from lerobot_sirius.recording.parallel import record_in_parallel


def record(cfg: RecordConfig) -> dict:
    """Record one session as configured; returns the summary (see ``loop.summarize``)."""
    if cfg.workers > 1:
        return record_in_parallel(cfg)
    if cfg.fleet.enabled:
        return record_fleet(cfg)
    with open_session(cfg) as session:
        return record_episodes(session)
