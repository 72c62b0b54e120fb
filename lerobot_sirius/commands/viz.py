"""``lerobot-sirius viz``: intervention timelines, workload per round and rollout playback in rerun.

Spawns a local viewer (default), writes ``--save=PATH.rrd`` (open it later with ``rerun PATH``), or
``--serve``s rerun's web viewer for a remote machine; ``--png=PATH`` also writes the timelines as a
figure. The session itself is :mod:`lerobot_sirius.viz.session`.
"""

from __future__ import annotations

import time

import draccus

from lerobot_sirius.stopping import Interrupted
from lerobot_sirius.viz.session import VizConfig, visualize


def main(argv: list[str]) -> int:
    cfg = draccus.parse(config_class=VizConfig, args=argv)
    summary = visualize(cfg)
    print(
        f"logged {summary['episodes']} episodes, {summary['frames']} rollout frames"
        + (f" to {cfg.save}" if cfg.save else "")
        + (f"; timelines figure {cfg.png}" if cfg.png else "")
    )
    if summary["url"] is not None:
        print(f"serving the recording: open {summary['url']} (Ctrl-C to stop)")
        try:
            while True:
                time.sleep(1.0)
        except Interrupted:
            return 0
    return 0
