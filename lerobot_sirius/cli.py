"""``lerobot-sirius <command> [--flags]``: one entry point, draccus-style flags per command.

Each command lives in ``lerobot_sirius.commands.<name>`` and exposes ``main(argv) -> int``; only
the command that runs is imported. Bad data or flags end in one ``error:`` line, never a traceback.
"""

from __future__ import annotations

import importlib
import sys

from draccus.utils import ParsingError

from lerobot_sirius.console import setup_console, split_verbose
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.stopping import as_interruption, resume_hint, stop_on_signals

COMMANDS: dict[str, str] = {
    "stats": "class counts, P(c), P*(c), w(c) and workload metrics of a dataset",
    "memory": "plan or apply episode eviction to a fixed-size memory",
    "eval": "autonomous success rate (95 % CI) of a policy or the scripted expert in simulation",
    "record": "record demonstrations or a gated deployment (operator takes over) into a round dataset",
    "train": "train a policy (bc_rnn, act, diffusion) with Sirius weighting on LeRobot's training loop",
    "rounds": "warm start + rounds of gated deployment and learning (the paper's protocol)",
    "study": "the paper's comparisons and ablations over seeds, resumable, with one report",
    "viz": "rerun: intervention timelines, workload per round, rollout playback",
    "push": "push a round/memory dataset or a trained policy to a hub",
    "pull": "pull a dataset or a policy from a hub into a local root",
    "import": "turn a lerobot-record dataset, a DAgger rollout or a robomimic HDF5 file into a round dataset",
    "export": "write a round dataset as a robomimic HDF5 file, class labels included",
    "risk-train": "fit the help-request predictor (intervention within H frames) on round datasets",
}
# Commands whose module name differs from the command (``import`` is a Python keyword, ``-`` no identifier).
MODULES: dict[str, str] = {"import": "import_demos", "risk-train": "risk_train"}

# Commands that print their own progress (banner, bars, a line per stage, a table): their console shows
# warnings and errors, not the INFO logs of the steps they run (docs/architecture.md, "Console").
QUIET_COMMANDS = ("rounds",)
# Boolean switches that may be given bare (``--json``) as well as draccus-style (``--json=true``).
BARE_SWITCHES = ("--json", "--resume", "--serve", "--dry_run", "--report_only")
GLOBAL_FLAGS = "  --verbose  show the third-party notes the commands hide, and debug logs"


def expand_switches(argv: list[str]) -> list[str]:
    """Turn bare boolean switches into the ``--flag=true`` form draccus expects."""
    return [f"{arg}=true" if arg in BARE_SWITCHES else arg for arg in argv]


def usage() -> str:
    width = max(map(len, COMMANDS))
    lines = [f"  {name:<{width}}  {text}" for name, text in COMMANDS.items()]
    return (
        "usage: lerobot-sirius <command> [--flags]\n\ncommands:\n"
        + "\n".join(lines)
        + "\n\nflags of every command:\n"
        + GLOBAL_FLAGS
    )


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(usage())
        return 0
    name, rest = argv[0], expand_switches(argv[1:])
    rest, verbose = split_verbose(rest)
    if name not in COMMANDS:
        print(f"lerobot-sirius: unknown command {name!r}\n\n{usage()}", file=sys.stderr)
        return 2
    setup_console(verbose, quiet=name in QUIET_COMMANDS)
    module = importlib.import_module(f"lerobot_sirius.commands.{MODULES.get(name, name)}")
    try:
        with stop_on_signals():
            return int(module.main(rest) or 0)
    except Exception as err:
        stop = as_interruption(err)
        if stop is None:
            return report_error(name, err, verbose)
        print(resume_hint(name, stop), file=sys.stderr)
        return stop.exit_code


def report_error(name: str, err: Exception, verbose: bool) -> int:
    """One ``error:`` line for bad data, flags or damaged files; anything else is re-raised."""
    if isinstance(err, (SiriusDataError, ParsingError)):
        print(f"lerobot-sirius {name}: error: {root_cause(err)}", file=sys.stderr)
        return 1
    if isinstance(err, OSError) and not verbose and err.filename is not None:
        print(f"lerobot-sirius {name}: error: {err.filename}: {err.strerror or err} (the data there is "
              "damaged or incomplete; --verbose shows where it was read)", file=sys.stderr)  # fmt: skip
        return 1
    raise err


def root_cause(err: BaseException) -> BaseException:
    """The SiriusDataError behind a draccus ParsingError (draccus wraps errors raised in configs)."""
    while not isinstance(err, SiriusDataError) and err.__cause__ is not None:
        err = err.__cause__
    return err


if __name__ == "__main__":
    raise SystemExit(main())
