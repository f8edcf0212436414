"""Operator subcommands: ``demo``, ``watch``, ``cmd``, ``report``.

- ``reconfleet demo [--out DIR] [--no-live] [--uavs N] [--quick]``: the whole system on this
  machine with nothing but the package (daemon.cli.demo).
- ``reconfleet watch [-c CONFIG | --connect tcp/HOST:PORT] [--fleet-id ID] [--no-live]``: the
  live terminal view of a daemon (daemon.ground.watch), local or on another machine.
- ``reconfleet cmd VERB [--yes] ...`` with VERB one of plan, start, pause, resume, abort, return,
  land: sends ``cmd/<verb>`` and prints the reply. abort and land ask for confirmation unless
  ``--yes``. Exit status: 0 ok, 1 the daemon refused (error reply), 3 no reply (no daemon, or not
  authorised: zenoh drops forbidden queries silently), 2 bad arguments. Every command carries
  its expiry (``--ttl``, default 3 s); ``resume`` names the pause it answers (``--pause-id``,
  default the status's ``pause_id`` at sending, printed).
- ``reconfleet report MISSION_DIR [--no-rlm]``: (re)builds report.png and report.html
  (daemon.reports.report).

Connection options (watch, cmd): ``-c CONFIG`` connects to the endpoints the config's daemon
listens on (and takes its fleet id); ``--connect ENDPOINT`` (repeatable) overrides them, e.g.
``tcp/192.168.1.20:7447`` for a daemon on another machine; ``--user NAME`` with the password in
``$RECONFLEET_PASSWORD`` (or asked on the terminal) and ``--root-ca FILE`` for TLS endpoints.
"""

from __future__ import annotations

import argparse
import contextlib
import getpass
import json
import os
import sys
from typing import Any

from daemon.errors import DaemonError

EXIT_OK, EXIT_REFUSED, EXIT_USAGE, EXIT_NO_REPLY = 0, 1, 2, 3
CONFIRM = {"abort": "abort the mission (hold, then return and land every vehicle)",
           "drop": "drop the vehicle from the mission for good (the others are re-planned)",
           "land": "land every vehicle where it is now"}


def add_connection_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("-c", "--config", help="reconfleet config YAML of the daemon")
    p.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help="zenoh endpoint of the daemon, e.g. tcp/127.0.0.1:7447 (repeatable)")
    p.add_argument("--fleet-id", help="fleet id (default: the config's, else 'default')")
    p.add_argument("--user", help="username when the daemon requires authentication; "
                   "password from $RECONFLEET_PASSWORD or asked")
    p.add_argument("--root-ca", help="CA certificate for tls/ endpoints")
    p.add_argument("--mode", choices=("peer", "client"), default=None,
                   help="zenoh mode (default: client with --user, else peer)")


def open_client(args: argparse.Namespace) -> tuple[Any, str, str]:
    """(open DaemonClient, endpoint description, fleet id) from the connection options."""
    from daemon.config import DEFAULT_ZENOH_ENDPOINT, load_config
    from daemon.ground.client import DaemonClient

    endpoints: list[str]
    fleet_id = "default"
    lease_ms = 2000
    if args.config:
        cfg = load_config(args.config)
        fleet_id = cfg.fleet_id
        endpoints = list(cfg.zenoh.listen) or list(cfg.zenoh.connect)
        lease_ms = cfg.zenoh.lease_ms
    else:
        endpoints = [DEFAULT_ZENOH_ENDPOINT]
    if args.connect:
        endpoints = list(args.connect)
    if args.fleet_id:
        fleet_id = args.fleet_id
    password = None
    if args.user:
        password = os.environ.get("RECONFLEET_PASSWORD")
        if password is None:
            if not sys.stdin.isatty():
                raise DaemonError("--user needs a password: set RECONFLEET_PASSWORD")
            password = getpass.getpass(f"zenoh password for {args.user}: ")
    mode = args.mode or ("client" if args.user else "peer")
    client = DaemonClient(fleet_id, connect=endpoints, mode=mode, user=args.user,
                          password=password, root_ca=args.root_ca, lease_ms=lease_ms)
    client.open()
    return client, ", ".join(endpoints), fleet_id


# ---- watch ----------------------------------------------------------------------------------
def cmd_watch(args: argparse.Namespace) -> int:
    from rich.console import Console

    from daemon.ground.watch import WatchModel, attach, run_watch

    client, where, fleet_id = open_client(args)
    try:
        model = WatchModel(fleet_id, endpoint=where)
        attach(client, model)
        live = not args.no_live and sys.stdout.isatty()
        with contextlib.suppress(KeyboardInterrupt):
            run_watch(client, model, live=live, console=Console(), duration_s=args.duration)
    finally:
        client.close()
    return EXIT_OK


# ---- cmd ------------------------------------------------------------------------------------
def _payload(args: argparse.Namespace) -> dict[str, Any]:
    body: dict[str, Any] = {}
    if args.verb == "plan":
        if args.scene:
            body["scene"] = args.scene
        if args.uavs is not None:
            body["n_uavs"] = args.uavs
        if args.seed is not None:
            body["seed"] = args.seed
        if args.params:
            try:
                params = json.loads(args.params)
            except ValueError as err:
                raise DaemonError(f"--params is not valid JSON: {err}") from err
            if not isinstance(params, dict):
                raise DaemonError("--params must be a JSON object")
            body["params"] = params
    elif args.verb == "start":
        if args.accept_incomplete:
            body["accept_incomplete"] = True
    elif args.verb == "drop":
        if not args.vehicle:
            raise DaemonError("drop needs --vehicle ID (the vehicle that leaves the mission)")
        body["vehicle"] = args.vehicle
    if args.reason and args.verb not in ("plan", "start"):
        body["reason"] = args.reason
    return body


def _current_pause(client: Any) -> int | None:
    """The pause the daemon's status shows now (what ``resume`` answers), said on stderr."""
    st = client.status_model()  # daemon.wire.models.StatusPayload (None: no well-formed answer)
    if st is None or st.pause_id is None:
        return None
    print(f"resume: answering pause {st.pause_id} ({st.pause_reason}), state {st.state}",
          file=sys.stderr)
    return st.pause_id


def confirm(verb: str, fleet_id: str) -> bool:
    """Ask on the terminal; False without a terminal (use --yes)."""
    if not sys.stdin.isatty():
        print(f"reconfleet: {verb} needs confirmation: run it on a terminal or pass --yes",
              file=sys.stderr)
        return False
    answer = input(f"{CONFIRM[verb]} on fleet {fleet_id}? type 'yes' to confirm: ")
    return answer.strip().lower() in ("y", "yes")


def cmd_cmd(args: argparse.Namespace) -> int:
    body = _payload(args)
    if args.verb in CONFIRM and not args.yes:
        fleet = args.fleet_id
        if fleet is None:
            from daemon.config import load_config

            fleet = load_config(args.config).fleet_id if args.config else "default"
        if not confirm(args.verb, fleet):
            print("not sent", file=sys.stderr)
            return EXIT_USAGE
    client, where, fleet_id = open_client(args)
    try:
        if args.verb == "resume":
            body["pause_id"] = args.pause_id if args.pause_id is not None else \
                _current_pause(client)
        reply = client.command(args.verb, body, timeout_s=args.timeout, ttl_s=args.ttl)
    finally:
        client.close()
    if args.json:
        print(json.dumps({"verb": reply.verb, "ok": reply.ok, "replied": reply.replied,
                          "error": reply.error, "state": reply.state,
                          "state_before": reply.state_before, "data": reply.data,
                          "rtt_s": round(reply.rtt_s, 4)}))
    elif not reply.replied:
        print(f"{args.verb}: {reply.error} (fleet {fleet_id} via {where})", file=sys.stderr)
    elif reply.ok:
        extra = "".join(f" {k}={v}" for k, v in reply.data.items())
        print(f"{args.verb}: ok, state {reply.state_before} -> {reply.state}{extra}")
    else:
        print(f"{args.verb}: refused: {reply.error}", file=sys.stderr)
    if not reply.replied:
        return EXIT_NO_REPLY
    return EXIT_OK if reply.ok else EXIT_REFUSED


# ---- report ---------------------------------------------------------------------------------
def cmd_report(args: argparse.Namespace) -> int:
    from daemon.reports import REPORT_HTML, build_report

    png = build_report(args.mission_dir, rlm=not args.no_rlm)
    print(f"wrote {png}")
    print(f"wrote {png.parent / REPORT_HTML}")
    return EXIT_OK


# ---- demo -----------------------------------------------------------------------------------
def cmd_demo(args: argparse.Namespace) -> int:
    import logging

    from daemon.cli.demo import DemoOptions, run_demo

    if not args.verbose:  # the view says what happens; library INFO lines would clutter it
        logging.getLogger().setLevel(logging.WARNING)
    return run_demo(DemoOptions(out_dir=args.out, live=not args.no_live and sys.stdout.isatty(),
                                n_uavs=args.uavs, quick=args.quick, keep_going=args.keep))


def register(sub: Any) -> None:
    d = sub.add_parser("demo", help="plan and fly the built-in demo with three simulated "
                       "vehicles, the daemon and a live view (no setup needed)")
    d.add_argument("--out", default="reconfleet-demo",
                   help="working directory for config, logs, missions (default ./reconfleet-demo)")
    d.add_argument("--no-live", action="store_true", help="plain log lines instead of the view")
    d.add_argument("--uavs", type=int, default=3, help="number of vehicles (1-9, default 3)")
    d.add_argument("--quick", action="store_true",
                   help="a short plan (one search per vehicle and its return, each ended by "
                   "its first viewpoint: about 30 s of flight, 10 photos) and the "
                   "simulator's quick takeoff/landing timing, for tests")
    d.add_argument("--keep", action="store_true",
                   help="keep the daemon and vehicles running after the mission (Ctrl-C stops)")
    d.set_defaults(func=cmd_demo)

    w = sub.add_parser("watch", help="live terminal view of a daemon over zenoh")
    add_connection_args(w)
    w.add_argument("--no-live", action="store_true", help="plain log lines instead of the view")
    w.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    w.set_defaults(func=cmd_watch)

    c = sub.add_parser("cmd", help="send a command to the daemon and print the reply")
    c.add_argument("verb", choices=("plan", "start", "pause", "resume", "abort", "return",
                                    "land", "drop", "next_sortie"))
    add_connection_args(c)
    c.add_argument("--yes", action="store_true", help="no confirmation for abort and land")
    c.add_argument("--reason", help="operator note (pause, resume, abort, return, land)")
    c.add_argument("--scene", help="plan: built-in scene or the configured scene")
    c.add_argument("--uavs", type=int, help="plan: number of vehicles")
    c.add_argument("--vehicle", help="drop: the vehicle that leaves the mission for good")
    c.add_argument("--seed", type=int, help="plan: random seed")
    c.add_argument("--params", help="plan: planner parameter overrides as JSON, e.g. "
                   "'{\"search\": {\"max_rounds\": 2}}'")
    c.add_argument("--pause-id", type=int, help="resume: the pause being answered (default: "
                   "the one the status shows now; a newer pause refuses the resume)")
    c.add_argument("--accept-incomplete", action="store_true",
                   help="start: fly a plan marked incomplete (short of its coverage target)")
    c.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the reply")
    c.add_argument("--ttl", type=float, default=3.0, help="seconds the command stays valid: "
                   "the daemon drops it unexecuted after that (at most --timeout)")
    c.add_argument("--json", action="store_true", help="print the reply as JSON")
    c.set_defaults(func=cmd_cmd)

    r = sub.add_parser("report", help="(re)build report.png and report.html of a mission "
                       "directory")
    r.add_argument("mission_dir")
    r.add_argument("--no-rlm", action="store_true",
                   help="skip the RLM before/after (needs the plan's scene; slow on big scenes)")
    r.set_defaults(func=cmd_report)
