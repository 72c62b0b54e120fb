"""``lerobot-sirius <command> [--flags]``: one entry point, draccus-style flags per command.

Each command lives in ``lerobot_sirius.commands.<name>`` and exposes ``main(argv) -> int``; modules
are imported lazily so that ``lerobot-sirius stats`` does not pay for torch or robosuite imports it
does not need.
"""

from __future__ import annotations

import importlib
import sys

from lerobot_sirius.labels import SiriusDataError

COMMANDS: dict[str, str] = {
    "stats": "class counts, P(c), P*(c), w(c) and workload metrics of a dataset",
    "memory": "plan or apply episode eviction to a fixed-size memory",
}


def usage() -> str:
    width = max(map(len, COMMANDS))
    lines = [f"  {name:<{width}}  {text}" for name, text in COMMANDS.items()]
    return "usage: lerobot-sirius <command> [--flags]\n\ncommands:\n" + "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(usage())
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"lerobot-sirius: unknown command {name!r}\n\n{usage()}", file=sys.stderr)
        return 2
    module = importlib.import_module(f"lerobot_sirius.commands.{name}")
    try:
        return int(module.main(rest) or 0)
    except SiriusDataError as err:
        print(f"lerobot-sirius {name}: error: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
