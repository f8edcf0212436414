"""``reconfleet sim``: run simulated PX4-compatible vehicles until stopped (Ctrl-C / SIGTERM).

Vehicle i (system id i+1, MAVLink component 1, a camera on component 100 and a gimbal on 154)
sends MAVLink 2 to 127.0.0.1:(base port + i), like PX4 SITL instance i, and answers wherever the
ground station's packets come from (it binds 127.0.0.1:(14580 + i) when free). Each vehicle has
its own home, which is also its local NED origin.

Where the vehicles stand:
  --plan PLAN.json   at the plan's launch points (homes through the plan's origin);
  -c CONFIG          at the config's fleet.vehicles[i].launch_enu_m, or the config scene's
                     default launch points; system ids and ports from the vehicles' URLs;
  neither            at the built-in demo scene's default launch points (those a default demo
                     plan uses), origin = the default GeoOrigin.

Timing: --profile px4_sih (default) boots, takes off and lands as PX4 v1.16 SIH does (healthy
after ~10 s, 10 m takeoff ~12 s, landing from 5 m ~14 s); --profile fast for quick tests.
Battery: --battery realistic (default) or sih (PX4 SIH: 100 -> 50 % in 30 s armed, then holds).

Fault injection: --fault VEHICLE:KIND:AT_S[:ARG] (repeatable), AT_S = seconds after start:
  uav2:link_drop:30:5         link silent (both ways) for 5 s from t = 30 s
  uav1:gps_loss:40[:10]       GPS lost at t = 40 s (for 10 s; for good without a duration)
  uav3:low_battery:60:12      battery set to 12 % (COM_LOW_BAT_ACT applies)
  uav1:slow:10:0.5            velocity limits halved
  uav2:drift:20:0,1.5,0       target slides east at 1.5 m/s (the vehicle wanders off)
  uav3:operator_mode:45:hold  an RC operator switches to Hold (also posctl, land, rtl)
  uav1:duplicate:0[:25,0]     a second autopilot with uav1's system id boots and sends to
                              uav1's port from 25 m east, 0 m north (a duplicated MAV_SYS_ID:
                              the preflight's single-autopilot guard refuses to arm)
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
from types import FrameType
from typing import Any
from urllib.parse import urlparse

import numpy as np

from fleet.errors import FleetError
from fleet.params import SimParams
from fleet.sim import SimFleet, SimVehicleSpec, parse_fault, sim_specs_for
from planner.params import GeoOrigin

log = logging.getLogger(__name__)

DEFAULT_SCENE = "demo"
PX4_BIND_OFFSET = 40  # PX4 SITL instance i listens on 14580 + i = 14540 + 40 + i


def register(sub: Any) -> None:
    p = sub.add_parser("sim", help="run simulated PX4-compatible vehicles (MAVLink over UDP)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--vehicles", "-n", type=int, default=None,
                   help="number of vehicles, 1..9 (default: the plan's or config's, else 3)")
    p.add_argument("--plan", help="stand at this plan's launch points")
    p.add_argument("-c", "--config", help="config file (YAML): fleet, scene, origin")
    p.add_argument("--base-port", type=int, default=14540,
                   help="vehicle i sends to 127.0.0.1:(P + i) (default 14540)")
    p.add_argument("--seed", type=int, default=0, help="noise, wind and gust seed")
    p.add_argument("--fault", action="append", default=[], metavar="SPEC",
                   help="VEHICLE:KIND:AT_S[:ARG], see above (repeatable)")
    p.add_argument("--speed", type=float, default=1.0, help="simulation speed factor")
    p.add_argument("--profile", choices=["px4_sih", "fast", "quick"], default="px4_sih",
                   help="boot/takeoff/landing timing: px4_sih as measured on PX4 SIH "
                   "(default), fast (3 s boot, quick takeoff and landing) or quick (1 s boot, "
                   "3 m/s climb, 1.5 m/s landing)")
    p.add_argument("--battery", choices=["realistic", "sih"], default="realistic",
                   help="battery: realistic drain (default), or PX4 SIH's (50 %% in 30 s, "
                   "holds, refills on disarm)")
    p.add_argument("--duration", type=float, default=None,
                   help="stop after this many seconds (default: run until stopped)")
    p.set_defaults(func=run)


def _specs_from_args(args: argparse.Namespace) -> list[SimVehicleSpec]:
    origin = GeoOrigin()
    launch: np.ndarray | None = None
    ids: list[str] | None = None
    cfg = None
    if args.plan:
        from planner.io import read_plan

        plan = read_plan(args.plan)
        origin = plan.origin
        launch = np.array([vp.launch_enu for vp in plan.vehicles], dtype=float)
        ids = [vp.id for vp in plan.vehicles]
    if args.config:
        from daemon.config import load_config

        cfg = load_config(args.config)
        if not args.plan:
            origin = cfg.scene.origin or GeoOrigin()
    n = args.vehicles
    if n is None:
        n = len(launch) if launch is not None else len(cfg.fleet.vehicles) if cfg else 3
    if not 1 <= n <= 9:
        raise FleetError(f"--vehicles must be 1 to 9, got {n}")
    if launch is not None and n > len(launch):
        raise FleetError(f"the plan has {len(launch)} launch points, {n} vehicles asked")
    if cfg is not None and n > len(cfg.fleet.vehicles):
        raise FleetError(f"the config has {len(cfg.fleet.vehicles)} vehicles, {n} asked")
    scene = cfg.scene.source if cfg is not None else DEFAULT_SCENE
    points = np.zeros((n, 3))
    for i in range(n):
        vc = cfg.fleet.vehicles[i] if cfg is not None else None
        if vc is not None and vc.launch_enu_m is not None:
            points[i] = vc.launch_enu_m
        elif launch is not None:
            points[i] = launch[i]
        else:
            points[i] = _scene_launch_points(scene, n)[i]
    specs = sim_specs_for(points, origin)
    out = []
    for i, s in enumerate(specs):
        vc = cfg.fleet.vehicles[i] if cfg is not None else None
        vid = vc.id if vc is not None else ids[i] if ids else s.id
        sysid = vc.system_id if vc is not None else s.system_id
        port = _url_port(vc.url) if vc is not None else None
        out.append(SimVehicleSpec(system_id=sysid, home=s.home, vehicle_id=vid,
                                  has_camera=vc.has_camera if vc is not None else True,
                                  target_port=port))
    return out


def _scene_launch_points(scene: str, n: int) -> np.ndarray:
    from planner.scene import SCENE_NAMES, default_launch_points

    if scene not in SCENE_NAMES:
        raise FleetError(f"scene {scene!r} is not built in: give every vehicle a launch_enu_m "
                         "in the config, or use --plan")
    return np.asarray(default_launch_points(scene, n), dtype=float)


def _url_port(url: str) -> int | None:
    """The UDP port of a MAVSDK url like udpin://127.0.0.1:14541 (None if it has none)."""
    try:
        return urlparse(url).port
    except ValueError:
        return None


def run(args: argparse.Namespace) -> int:
    specs = _specs_from_args(args)
    faults = [parse_fault(f) for f in args.fault]
    fleet = SimFleet(specs, base_port=args.base_port, seed=args.seed,
                     params=SimParams(timing_profile=args.profile, battery_profile=args.battery),
                     speed=args.speed, bind_base_port=args.base_port + PX4_BIND_OFFSET,
                     faults=faults)
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    in_main = threading.current_thread() is threading.main_thread()
    if in_main:
        for s in old:
            signal.signal(s, on_signal)
    try:
        fleet.start()
        for v in fleet.vehicles:
            h = v.spec.home
            print(f"{v.id}: sysid {v.system_id} -> udp 127.0.0.1:{v.port} (listening on "
                  f"127.0.0.1:{v.link.local_port}) home {h.lat:.7f} {h.lon:.7f} {h.alt:.2f} m"
                  f"{'' if v.camera else ' (no camera)'}", flush=True)
        for f in faults:
            print(f"fault: {f.vehicle} {f.kind} at {f.at_s:g} s {f.arg}", flush=True)
        stop.wait(args.duration)
        if fleet.errors:
            print(f"reconfleet: simulator failed: {fleet.errors[0]!r}", file=sys.stderr)
            return 1
        return 0
    finally:
        fleet.stop()
        if in_main:
            for signum, handler in old.items():
                signal.signal(signum, handler)
