"""Worker processes (study stages, parallel rounds stages, evaluation and recording workers) start from
a fork server that has imported torch, LeRobot and this package once.

A spawned process imports them afresh: about 8 s of CPU on a 2-core machine, paid by every stage of a
study and every worker of every evaluation. The fork server pays it once per command and forks each
worker from that state (docs/architecture.md, "Worker processes"). A plain fork of the command itself
is not used: it may hold OpenGL contexts, torch thread pools, rerun or tqdm threads that a child must
not inherit; the fork server holds nothing but the imports.

A fork server keeps the environment it started with, so what a worker needs from its command (the
console settings, torch's thread count) is passed to it as arguments, never through ``os.environ``.
"""

from __future__ import annotations

import multiprocessing
from multiprocessing.context import BaseContext

# Imported once by the fork server: the modules workers run (with torch and LeRobot) and the console
# script's own module, which multiprocessing imports again in every new process through the script.
# None of them loads robosuite or prints anything: robosuite's import-time notes must come after a
# worker has set up its console, which drops them. (multiprocessing's "__main__" entry would preload a
# main script, but Python 3.11 to 3.13 never pass it its path, so a user's script still runs again in
# each worker, as it does under spawn.)
PRELOAD = (
    "lerobot_sirius.cli",
    "lerobot_sirius.evaluation",
    "lerobot_sirius.recording.parallel",
    "lerobot_sirius.rounds.pipeline",
    "lerobot_sirius.study.local_launcher",
)


def worker_context() -> BaseContext:
    """The multiprocessing context every worker process of this package is started from."""
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(list(PRELOAD))
    return context
