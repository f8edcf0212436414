"""The ``reconfleet`` command: a thin dispatcher over the subcommand modules.

Each module in ``COMMAND_MODULES`` exposes ``register(subparsers)``, which adds its subcommands
and sets ``func(args) -> int`` on each. User errors (the packages' exception trees) are printed as
one line naming the problem, with no traceback, and exit with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import logging
import os
import sys
from collections.abc import Sequence

from daemon.errors import DaemonError
from fleet.errors import FleetError
from planner.errors import PlannerError

#: each subcommand and the module that registers it: ``main`` imports only the module of the
#: command it runs (``reconfleet cmd`` needs zenoh, not the planner, the simulator or matplotlib);
#: ``reconfleet --help`` and unknown commands import every module
COMMANDS: dict[str, str] = {
    "scene": "daemon.cli.scene_cmd",
    "inspect": "daemon.cli.inspect_cmd",
    **dict.fromkeys(("plan", "evaluate", "show", "export", "baseline"), "daemon.cli.plan_cmd"),
    "sim": "daemon.cli.sim_cmd",
    "fly": "daemon.cli.fly",
    "daemon": "daemon.cli.daemon_cmd",
    **dict.fromkeys(("demo", "watch", "cmd", "report"), "daemon.cli.ops"),
    "reconstruct": "daemon.cli.reconstruct_cmd",
}
COMMAND_MODULES = tuple(dict.fromkeys(COMMANDS.values()))

#: third-party loggers kept at INFO under ``-v``: matplotlib's font manager logs every font it
#: scores at DEBUG (~3000 lines for the mission report: seconds of CPU in the rich handler)
CHATTY_LOGGERS = ("matplotlib", "PIL")

log = logging.getLogger(__name__)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``reconfleet`` parser; with a known ``command``, only that command's module is
    imported and registered (the others' subcommands are then absent)."""
    parser = argparse.ArgumentParser(
        prog="reconfleet",
        description="Plan and fly cooperative image-capture missions for 3D reconstruction.",
    )
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    modules = (COMMANDS[command],) if command in COMMANDS else COMMAND_MODULES
    for name in modules:
        if importlib.util.find_spec(name) is None:
            continue
        importlib.import_module(name).register(sub)
    return parser


def command_of(argv: Sequence[str]) -> str | None:
    """The subcommand named in ``argv`` (the first word that is not an option: the only global
    option, ``-v``, takes no value), or None."""
    return next((a for a in argv if not a.startswith("-")), None)


def setup_logging(verbosity: int) -> None:
    level = logging.WARNING - 10 * min(verbosity + 1, 2)
    try:
        from rich.console import Console
        from rich.logging import RichHandler

        handler: logging.Handler = RichHandler(
            console=Console(stderr=True), show_path=False, rich_tracebacks=False
        )
        fmt = "%(name)s: %(message)s"
    except ImportError:  # pragma: no cover - rich is a dependency
        handler = logging.StreamHandler(sys.stderr)
        fmt = "%(levelname)s %(name)s: %(message)s"
    handler.setFormatter(logging.Formatter(fmt))
    root = logging.getLogger()
    root.handlers[:] = [handler]
    root.setLevel(level)
    for name in CHATTY_LOGGERS:  # their DEBUG is thousands of lines per figure (font matching)
        logging.getLogger(name).setLevel(max(level, logging.INFO))


def main(argv: Sequence[str] | None = None) -> int:
    # pyswarms reconfigures the root logger on import unless LOG_CFG points at an
    # incremental config; planner.alloc.allocation sets it too, this covers every entry point.
    os.environ.setdefault("RECONFLEET_CLI", "1")
    words = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(command_of(words))
    args = parser.parse_args(words)
    setup_logging(args.verbose)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    try:
        return int(func(args) or 0)
    except (PlannerError, FleetError, DaemonError) as err:
        print(f"reconfleet: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("reconfleet: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
