"""Plan export for outside tools: QGroundControl ``.plan`` files and GeoJSON.

Every geodetic coordinate comes from ``planner.frames.enu_to_geodetic`` (the plan's origin; the
altitude is the origin's, metres above the WGS84 ellipsoid, as in GeoOrigin).

QGroundControl (``<vehicle>.plan``, one per vehicle, ``fileType`` "Plan", mission version 2):
``plannedHomePosition`` is the launch point; the items are SimpleItems: NAV_TAKEOFF (22) to the
start altitude, then along the trajectory a NAV_WAYPOINT (16, frame 3 = altitude relative to
home, param 4 = heading in degrees) at every capture point and at trajectory samples at most
``max_gap_s`` apart between captures; DO_CHANGE_SPEED (178) before a waypoint whenever the planned
speed there differs from the last commanded one by more than 0.5 m/s; at a capture,
DO_MOUNT_CONTROL (205: pitch, roll 0, yaw relative to the vehicle 0, mode 2 = MAVLink targeting)
and IMAGE_START_CAPTURE (2000: one image); finally a waypoint at the start point and NAV_LAND
(21). A waypoint mission only approximates the quintic trajectory (the autopilot plans its own
curves between waypoints); the reconfleet daemon flies the trajectory itself.

GeoJSON (RFC 7946, [lon, lat, alt]): ``trajectories.geojson`` with one LineString per vehicle
(sampled every ``sample_dt_s``), ``captures.geojson`` with one Point per capture; properties carry
the vehicle id, times, headings and gimbal pitch in degrees and the ENU position.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from planner import atomic
from planner.frames import enu_to_geodetic
from planner.io.planfile import Plan, VehiclePlan

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_CMD_DO_MOUNT_CONTROL = 205
MAV_CMD_IMAGE_START_CAPTURE = 2000
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_QUADROTOR = 2


def _atomic_write(path: Path, data: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic.write_text(path, json.dumps(data, indent=1, allow_nan=False), mode=0o644)


def _num(x: float) -> float | None:
    return None if not math.isfinite(x) else round(float(x), 8)


class _Items:
    def __init__(self) -> None:
        self.items: list[dict[str, Any]] = []

    def add(self, cmd: int, params: list[float], frame: int = MAV_FRAME_MISSION,
            alt: float | None = None) -> None:
        item: dict[str, Any] = {"autoContinue": True, "command": cmd,
                                "doJumpId": len(self.items) + 1, "frame": frame,
                                "params": [_num(p) for p in params], "type": "SimpleItem"}
        if alt is not None:
            item.update({"AMSLAltAboveTerrain": None, "Altitude": round(alt, 3),
                         "AltitudeMode": 1})
        self.items.append(item)


def qgc_plan(plan: Plan, vehicle: VehiclePlan, max_gap_s: float = 5.0) -> dict[str, Any]:
    """The QGroundControl plan (a dict) of one vehicle. See the module docstring."""
    tr = vehicle.trajectory
    launch = np.asarray(vehicle.launch_enu, dtype=np.float64)
    home = enu_to_geodetic(launch, plan.origin)
    it = _Items()

    def waypoint(t: float, yaw_deg: float) -> None:
        p = tr.position(t)
        g = enu_to_geodetic(p, plan.origin)
        it.add(MAV_CMD_NAV_WAYPOINT, [0, 1.0, 0, yaw_deg, g[0], g[1], p[2] - launch[2]],
               MAV_FRAME_GLOBAL_RELATIVE_ALT, alt=float(p[2] - launch[2]))

    start = tr.position(tr.start_s)
    gs = enu_to_geodetic(start, plan.origin)
    it.add(MAV_CMD_NAV_TAKEOFF, [0, 0, 0, math.nan, gs[0], gs[1], start[2] - launch[2]],
           MAV_FRAME_GLOBAL_RELATIVE_ALT, alt=float(start[2] - launch[2]))
    caps = sorted(vehicle.captures, key=lambda c: c.t_s)
    times: list[tuple[float, int | None]] = [(c.t_s, k) for k, c in enumerate(caps)]
    fill: list[tuple[float, int | None]] = []
    knots = [tr.start_s] + [c.t_s for c in caps] + [tr.duration_s]
    for a, b in itertools.pairwise(knots):
        n = math.floor((b - a) / max_gap_s)
        fill += [(a + (b - a) * (i + 1) / (n + 1), None) for i in range(n)]
    speed_cmd = -1.0
    for t, k in sorted(times + fill, key=lambda x: x[0]):
        v = float(np.linalg.norm(tr.derivative(t, 1)))
        if abs(v - speed_cmd) > 0.5 and v > 0.5:
            it.add(MAV_CMD_DO_CHANGE_SPEED, [1, round(v, 2), -1, 0, 0, 0, 0])
            speed_cmd = v
        yaw_deg = math.degrees(float(tr.yaw(t))) % 360.0
        waypoint(t, yaw_deg)
        if k is not None:
            c = caps[k]
            it.add(MAV_CMD_DO_MOUNT_CONTROL, [math.degrees(c.gimbal_pitch_rad), 0, 0, 0, 0, 0, 2])
            it.add(MAV_CMD_IMAGE_START_CAPTURE, [0, 0, 1, 0, math.nan, math.nan, math.nan])
    end = tr.position(tr.duration_s)
    waypoint(tr.duration_s, math.degrees(float(tr.yaw(tr.duration_s))) % 360.0)
    ge = enu_to_geodetic(end, plan.origin)
    it.add(MAV_CMD_NAV_LAND, [0, 0, 0, math.nan, ge[0], ge[1], 0.0],
           MAV_FRAME_GLOBAL_RELATIVE_ALT, alt=0.0)
    lim = plan.params.get("limits", {}) if isinstance(plan.params, dict) else {}
    cruise = float(lim.get("v_xy_mps", 5.0)) if isinstance(lim, dict) else 5.0
    return {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": cruise, "firmwareType": MAV_AUTOPILOT_PX4, "globalPlanAltitudeMode": 1,
            "hoverSpeed": cruise, "items": it.items,
            "plannedHomePosition": [round(float(home[0]), 8), round(float(home[1]), 8),
                                    round(float(home[2]), 3)],
            "vehicleType": MAV_TYPE_QUADROTOR, "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


def geojson(plan: Plan, sample_dt_s: float = 1.0) -> tuple[dict[str, Any], dict[str, Any]]:
    """(trajectories FeatureCollection, captures FeatureCollection). See the module docstring."""
    lines, points = [], []
    for v in plan.vehicles:
        _, pos = v.trajectory.sample(sample_dt_s)
        g = enu_to_geodetic(pos, plan.origin)
        lines.append({"type": "Feature", "geometry": {
            "type": "LineString",
            "coordinates": [[round(float(b), 8), round(float(a), 8), round(float(c), 3)]
                            for a, b, c in g]},
            "properties": {"vehicle": v.id, "kind": "trajectory",
                           "duration_s": round(v.trajectory.duration_s, 3),
                           "length_m": round(v.trajectory.length_m(), 2),
                           "n_captures": len(v.captures)}})
        for k, c in enumerate(v.captures):
            p = np.asarray(c.pos_enu, dtype=np.float64)
            gc = enu_to_geodetic(p, plan.origin)
            points.append({"type": "Feature", "geometry": {
                "type": "Point",
                "coordinates": [round(float(gc[1]), 8), round(float(gc[0]), 8),
                                round(float(gc[2]), 3)]},
                "properties": {"vehicle": v.id, "kind": "capture", "index": k,
                               "t_s": round(c.t_s, 3),
                               "yaw_deg": round(math.degrees(c.yaw_rad) % 360.0, 2),
                               "gimbal_pitch_deg": round(math.degrees(c.gimbal_pitch_rad), 2),
                               "enu_m": [round(float(x), 3) for x in p]}})
    return ({"type": "FeatureCollection", "features": lines},
            {"type": "FeatureCollection", "features": points})


def export_plan(plan: Plan, fmt: str, out_dir: str | Path) -> list[Path]:
    """Write the export files of ``fmt`` ("qgc" or "geojson") into out_dir; returns the paths."""
    d = Path(out_dir)
    written: list[Path] = []
    if fmt == "qgc":
        for v in plan.vehicles:
            p = d / f"{v.id}.plan"
            _atomic_write(p, qgc_plan(plan, v))
            written.append(p)
    elif fmt == "geojson":
        lines, points = geojson(plan)
        for name, data in (("trajectories.geojson", lines), ("captures.geojson", points)):
            _atomic_write(d / name, data)
            written.append(d / name)
    else:
        raise ValueError(f"unknown export format {fmt!r} (qgc or geojson)")
    return written
