"""Worker start-up: spawned processes against the fork server every worker now starts from.

Starts ``--repeats`` pools of ``--workers`` processes one after the other, each worker importing what
an evaluation worker imports (``lerobot_sirius.evaluation``) and returning, once with multiprocessing's
``spawn`` context and once with ``lerobot_sirius.executor.local.worker_context()``, and prints the wall time
of each pool (start to last worker done). The first fork-server pool includes starting the server;
a command such as ``study`` or ``rounds`` starts many pools, so the later ones are its usual cost.

    python scripts/bench_workers.py --workers 2 --repeats 3 --json outputs/bench_workers.json
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import time
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")

from lerobot_sirius.executor.local import worker_context
from lerobot_sirius.formatting import format_table


def imported(_: int) -> int:
    """In a worker: import what an evaluation worker runs."""
    import lerobot_sirius.evaluation  # noqa: F401

    return os.getpid()


def pool_times(context: multiprocessing.context.BaseContext, workers: int, repeats: int) -> list[float]:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        with context.Pool(workers) as pool:
            pool.map(imported, range(workers))
        times.append(time.perf_counter() - start)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    load_before = os.getloadavg()[0]
    results = {
        "spawn": pool_times(multiprocessing.get_context("spawn"), args.workers, args.repeats),
        "fork server": pool_times(worker_context(), args.workers, args.repeats),
    }
    load_after = os.getloadavg()[0]
    rows = [[name, *(f"{t:.2f}" for t in times)] for name, times in results.items()]
    header = ["start method", *(f"pool {i + 1} (s)" for i in range(args.repeats))]
    print(f"{args.workers} workers per pool; load average {load_before:.1f} before, {load_after:.1f} after")
    print(format_table(header, rows))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        summary = {"workers": args.workers, "pool_s": results, "load_average": [load_before, load_after]}
        args.json.write_text(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
