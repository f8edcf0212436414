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

COMMAND_MODULES = (
    "daemon.cli.scene_cmd",  # scene
    "daemon.cli.inspect_cmd",  # inspect
    "daemon.cli.plan_cmd",  # plan, evaluate, show, export, baseline
    "daemon.cli.sim_cmd",  # sim
    "daemon.cli.fly",  # fly
    "daemon.cli.daemon_cmd",  # daemon
    "daemon.cli.ops",  # demo, watch, cmd, report
    "daemon.cli.reconstruct_cmd",  # reconstruct
)

log = logging.getLogger(__name__)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="reconfleet",
        description="Plan and fly cooperative image-capture missions for 3D reconstruction.",
    )
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        if importlib.util.find_spec(name) is None:
            continue
        importlib.import_module(name).register(sub)
    return parser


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


def main(argv: Sequence[str] | None = None) -> int:
    # pyswarms reconfigures the root logger on import unless LOG_CFG points at an
    # incremental config; planner.alloc.allocation sets it too, this covers every entry point.
    os.environ.setdefault("RECONFLEET_CLI", "1")
    parser = build_parser()
    args = parser.parse_args(argv)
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
