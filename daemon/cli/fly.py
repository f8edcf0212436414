"""``reconfleet fly PLAN.json [-c CONFIG]``: connect, preflight and fly a plan.

Ctrl-C or SIGTERM once: the mission clock pauses (smooth deceleration) and every vehicle is put
in Hold; a second one: every vehicle lands where it is. During the take-off (before the mission
clock starts) the first one lands at once, as the daemon's stop does. While it flies, ``fly``
takes commands from its terminal (keys: p pause, r resume, h hold, a abort, t return, l land, s
status) and on a control socket (``--control``, default ``control.sock`` in the mission
directory; see ``daemon.cli.fly_control``). Any failure after arming ends with every vehicle
landed (planned return legs first when the mission clock ran) or the land timeout reported per
vehicle.

Exit status: 0 when every vehicle landed and every planned capture was taken; 1 when every
vehicle landed but the mission did not complete (paused and landed, aborted, a failure after
arming); 2 for user errors, nothing armed (bad plan, bad config, a vehicle that does not answer,
a failed preflight); 3 when a vehicle was not confirmed disarmed on the ground within
``land_timeout_s`` (each one is named with its state); 130 interrupted before take-off. A
mission directory is written under the config's ``missions_dir`` (default ``missions`` in the
current directory): the plan, config, events, telemetry per vehicle, the capture manifest and a
summary (the daemon's format, daemon.service.fly_runner: ``outcome``, ``vehicle_state`` per vehicle,
``error``).

Before anything is written or any vehicle is connected, the plan goes through the gate
(``fleet.safety.plan_gate``): the full validity check under the config in force (its d_safe, d_clear
and limits: the plan's own numbers never replace them), the launch points, the scene where it is
at hand; a plan marked incomplete needs ``--accept-incomplete``. A refused plan exits 2 with
every reason, nothing armed.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import signal
import sys
from pathlib import Path
from typing import Any

from daemon.cli.fly_control import HELP, FlyControl
from daemon.config import load_config
from daemon.service.fly_runner import FlyOutcome, flight_summary, fly_mission
from fleet.errors import FleetError
from fleet.link import default_fleet
from fleet.mission import FleetMission, LocalReplanner, MissionRecorder, os_error_text
from fleet.safety import gate_plan
from planner.io import Plan, plan_to_json, read_plan

log = logging.getLogger(__name__)
SIGNALS = (signal.SIGINT, signal.SIGTERM)


def register(sub: Any) -> None:
    p = sub.add_parser("fly", help="fly a plan on the fleet (MAVSDK, PX4 offboard)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("plan", help="plan file (reconfleet.plan/1 JSON)")
    p.add_argument("-c", "--config", help="config file (YAML); default: the built-in fleet of "
                   "as many vehicles as the plan has, PX4 SITL ports 14540+i")
    p.add_argument("--missions-dir", help="where the mission directory goes "
                   "(default: the config's missions_dir)")
    p.add_argument("--control", metavar="PATH", help="control socket (default: control.sock "
                   "in the mission directory)")
    p.add_argument("--no-keys", action="store_true", help="do not read commands from stdin")
    p.add_argument("--no-report", action="store_true", help="skip the report figure at the end "
                   "(make it later with `reconfleet report MISSION_DIR`)")
    p.add_argument("--accept-incomplete", action="store_true",
                   help="fly a plan marked incomplete (stopped short of its coverage target)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    plan = read_plan(args.plan)
    cfg = load_config(args.config)
    fleet = cfg.fleet if args.config else default_fleet(len(plan.vehicles))
    check = gate_plan(plan, fleet, cfg.planner, cfg.flight,  # before anything is written
                      accept_incomplete=args.accept_incomplete)
    for note in check.notes:
        print(f"reconfleet fly: note: {note}", file=sys.stderr)
    check.raise_if_refused(args.plan)
    root = Path(args.missions_dir or cfg.missions_dir)
    recorder = open_mission_dir(root, plan, args.plan, {
        "config": cfg.model_dump(mode="json"), "fleet": fleet.model_dump(mode="json"),
        "config_path": args.config, "plan_path": args.plan, "plan_check": check.to_dict()})
    mission = FleetMission(plan, fleet, cfg.flight, cfg.planner.safety, recorder)
    replanner = None  # re-planning when a vehicle drops out
    if cfg.flight.dropout_link_timeout_s is not None or cfg.flight.dropout_on_takeover:
        replanner = mission.replanner = LocalReplanner(plan)
    print(f"reconfleet fly: {len(plan.vehicles)} vehicles, mission directory {recorder.dir}",
          file=sys.stderr)
    control = Path(args.control) if args.control else recorder.dir / "control.sock"
    return asyncio.run(_fly(mission, recorder, control, keys=not args.no_keys,
                            report=not args.no_report, replanner=replanner))


def open_mission_dir(root: Path, plan: Plan, plan_path: str,
                     config_snapshot: dict[str, Any]) -> MissionRecorder:
    """``reconfleet fly``'s mission directory under ``root``: its plan.json is ``plan``, the
    plan read (once), checked and flown, serialised from memory; not ``plan_path`` copied
    again (the file may have changed since it was read), as the daemon does
    (daemon.service.persistence.MissionLog.create)."""
    recorder = MissionRecorder.create(root, Path(plan_path).stem)
    dst = recorder.dir / "plan.json"
    recorder.write_plan(json.loads(plan_to_json(plan, str(plan_path), plan_file=str(dst))))
    recorder.write_config_snapshot(config_snapshot)
    return recorder


async def _fly(mission: FleetMission, recorder: MissionRecorder, control_path: Path,
               keys: bool = True, report: bool = True,
               replanner: LocalReplanner | None = None) -> int:
    loop = asyncio.get_running_loop()
    presses = 0
    pending: set[asyncio.Task[None]] = set()
    main_task = asyncio.current_task()

    def stop_before_takeoff() -> None:
        if main_task is not None:
            main_task.cancel()

    def on_signal(signame: str) -> None:
        nonlocal presses
        presses += 1
        if mission.phase in ("idle", "connecting", "preflight"):
            stop_before_takeoff()
            return
        if mission.phase in ("landing", "landed", "aborted", "failed"):
            print(f"\nreconfleet fly: {signame}: landing in progress, waiting for every "
                  "vehicle on the ground", file=sys.stderr)
            return
        if mission.phase == "swap":  # between sorties, every vehicle down: end the mission
            presses = 2
        if mission.phase == "takeoff":  # no Hold in the take-off (FleetMission.hold): land
            presses = 2
        coro = mission.hold(signame) if presses == 1 else mission.land()
        print(f"\nreconfleet fly: {signame}: " + ("pausing and holding (again lands)"
                                                 if presses == 1 else "landing every vehicle"),
              file=sys.stderr)
        t = loop.create_task(_guard(coro))
        pending.add(t)
        t.add_done_callback(pending.discard)

    ctl = FlyControl(mission, stop_before_takeoff)
    for sig in SIGNALS:
        loop.add_signal_handler(sig, on_signal, sig.name)

    ended: list[FlyOutcome] = []

    async def finish(outcome: FlyOutcome) -> None:
        ended.append(outcome)
        for sig in SIGNALS:
            loop.remove_signal_handler(sig)
        await ctl.close()
        for t in list(pending):
            t.cancel()
        try:  # a summary that cannot be written (disk full) must not hide the flight's end
            recorder.finish(flight_summary(mission, outcome, mission_id=recorder.dir.name))
        except OSError as err:
            recorder.close()
            print(f"reconfleet fly: cannot write summary.json in {recorder.dir}: "
                  f"{os_error_text(err)}", file=sys.stderr)
        await mission.close()
        if replanner is not None:
            replanner.close()

    try:
        try:
            path = await ctl.start_socket(control_path)
            print(f"reconfleet fly: control socket {path}; {HELP}", file=sys.stderr)
        except OSError as err:
            log.warning("no control socket at %s: %s", control_path, err)
        if keys:
            ctl.start_terminal()
        if replanner is not None:  # the plan's scene prepared in the re-planner's process meanwhile
            t = loop.create_task(_guard(replanner.warm()))
            pending.add(t)
            t.add_done_callback(pending.discard)
        await fly_mission(mission, finish)
    except asyncio.CancelledError:
        if not ended:  # stopped while the control socket opened
            await finish(FlyOutcome(mission.result(), None, True, mission.armed_once))
        if not mission.armed_once:
            print("reconfleet fly: interrupted before takeoff", file=sys.stderr)
            return 130
    outcome = ended[0]
    error = outcome.error
    if error is not None and not isinstance(error, FleetError | asyncio.CancelledError):
        raise error  # a bug: the summary is written, the traceback shown
    if isinstance(error, FleetError) and not mission.armed_once:
        raise error  # nothing armed: a user error (exit 2)
    result = outcome.result
    if error is not None:
        print(f"reconfleet fly: flight failed after arming: {error}", file=sys.stderr)
    if report:
        await _write_report(recorder.dir)
    ok = result.success and error is None
    print(f"reconfleet fly: {'OK' if ok else 'NOT COMPLETE'}: phase {result.phase}, "
          f"landed {sum(result.landed.values())}/{len(result.landed)}, captures "
          f"{result.captures_taken}/{result.captures_planned}, min separation "
          f"{result.min_separation_m:.2f} m, tracking RMS "
          + ", ".join(f"{k} {v:.2f} m" for k, v in result.tracking_rms_m.items())
          + f"; summary in {recorder.dir / 'summary.json'}", file=sys.stderr)
    for row in result.sorties:  # a plan with sorties (fleet.mission.sorties)
        print(f"reconfleet fly: sortie {row['sortie']}/{result.sorties_planned}: "
              f"{row['duration_s']:.0f} s, captures {row['captures_taken']}/"
              f"{row['captures_planned']}, battery at the end " + ", ".join(
                  f"{k} {v} %" for k, v in row["battery_pct_end"].items()), file=sys.stderr)
    stuck = {vid: s for vid, s in result.vehicle_state.items() if s != "landed"}
    for vid, s in stuck.items():
        print(f"reconfleet fly: {vid} NOT CONFIRMED ON THE GROUND: {s}", file=sys.stderr)
    if stuck:
        return 3
    return 0 if ok else 1


async def _write_report(mission_dir: Path) -> None:
    from daemon.reports import build_report

    try:
        png = await asyncio.to_thread(build_report, mission_dir)
    except Exception as err:  # a report never fails a flown mission
        log.warning("mission report failed: %s", err)
        return
    print(f"reconfleet fly: report {png}", file=sys.stderr)


async def _guard(coro: Any) -> None:
    try:
        await coro
    except FleetError as err:
        print(f"reconfleet fly: {err}", file=sys.stderr)
