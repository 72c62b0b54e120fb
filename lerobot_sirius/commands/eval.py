"""``lerobot-sirius eval``: autonomous success rate of a policy (or the scripted expert) in simulation.

    lerobot-sirius eval --policy.path=DIR --env.task=NutAssemblySquare \\
        --eval.n_episodes=50 --eval.n_workers=2 [--eval.seed=0] [--json]
    lerobot-sirius eval --policy.type=expert --env.task=Lift
    lerobot-sirius eval ... --eval.backend=ray --eval.n_workers=8 [--ray.address=auto]

Episode ``i`` uses seed ``eval.seed + i``, whatever the number of workers or where they run; see
:mod:`lerobot_sirius.evaluation`.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import draccus

from lerobot_sirius.evaluation import EvalCommandConfig, run_eval


def format_table(result: dict) -> str:
    low, high = result["success_ci95"]
    lines = [
        f"task {result['task']}  policy {result['policy']}  episodes {result['n_episodes']}  "
        f"workers {result['n_workers']} ({result['backend']})",
        f"success rate {result['success_rate']:.1%}  (95 % CI {low:.1%} - {high:.1%})",
        f"mean episode length {result['mean_episode_length']:.1f}  "
        f"({result['episodes_per_minute']:.1f} episodes/min, {result['wall_s']:.1f} s)",
        "",
        f"{'seed':>6}  {'success':>7}  {'length':>6}",
    ]
    lines += [f"{e['seed']:>6}  {e['success']!s:>7}  {e['length']:>6}" for e in result["episodes"]]
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    # ``--json`` alone is a switch; draccus wants a value.
    argv = ["--json=true" if arg == "--json" else arg for arg in argv]
    cfg = draccus.parse(EvalCommandConfig, args=argv)
    result = run_eval(cfg, progress=sys.stderr.isatty() or not cfg.json)
    if cfg.output is not None:
        Path(cfg.output).parent.mkdir(parents=True, exist_ok=True)
        Path(cfg.output).write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2) if cfg.json else format_table(result))
    return 0
