"""What a mission directory holds, loaded for the report (``daemon.reports.report``): the plan, the
telemetry tracks, the capture manifest, the separations and the loss maps before/after.
See ``daemon.reports.report`` for the layout read and the two telemetry shapes."""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from daemon.errors import DaemonError
from planner.arrays import BoolArray, FloatArray

if TYPE_CHECKING:
    from planner.io import Plan

log = logging.getLogger(__name__)

REPORT_PNG = "report.png"
REPORT_HTML = "report.html"
PLAN_SAMPLE_S = 0.2
SEPARATION_GRID_S = 0.1


class ReportError(DaemonError):
    """A mission directory cannot be reported on; ``path`` names it."""

    def __init__(self, path: str | Path, reason: str) -> None:
        super().__init__(f"{path}: {reason}")
        self.path = str(path)


@dataclass
class Track:
    """One vehicle's flown telemetry. Arrays: t_s (n,) s since the first record of the mission
    (wall time or index-based, see the module doc), mission_t_s (n,), pos_enu (n, 3) metres ENU,
    in_air (n,) bool, tracking_error_m (n,) (NaN where unknown), battery_pct (n,)."""

    vehicle_id: str
    t_s: FloatArray
    mission_t_s: FloatArray
    pos_enu: FloatArray
    in_air: BoolArray
    tracking_error_m: FloatArray
    battery_pct: FloatArray
    t_unix0: float | None = None

    @property
    def flown_length_m(self) -> float:
        p = self.pos_enu[self.in_air]
        return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(p) > 1 else 0.0


@dataclass
class MissionData:
    directory: Path
    plan: Plan | None
    plan_error: str | None
    tracks: dict[str, Track]
    captures: list[dict[str, Any]]
    events: list[dict[str, Any]]
    summary: dict[str, Any] | None
    state: dict[str, Any] | None
    config: dict[str, Any] | None
    notes: list[str] = field(default_factory=list)

    @property
    def d_safe_m(self) -> float:
        """The flight's d_safe: the config snapshot's, else the plan's, else the default."""
        from planner.params import SafetyParams

        for c in (self.config or {}, (self.config or {}).get("config") or {}):
            d = ((c.get("planner") or {}).get("safety") or {}).get("d_safe_m") \
                if isinstance(c, dict) else None
            if isinstance(d, int | float):
                return float(d)
        if self.plan is not None:
            d = (self.plan.params.get("safety") or {}).get("d_safe_m")
            if isinstance(d, int | float):
                return float(d)
        return SafetyParams().d_safe_m


def _read_json(path: Path) -> Any | None:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as err:
        log.warning("%s: unreadable (%s)", path, err)
        return None


def _read_jsonl(path: Path) -> list[dict[str, Any]]:
    """Records of a JSON-lines file; a torn last line (crash) is skipped."""
    out: list[dict[str, Any]] = []
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return out
    for line in text.splitlines():
        line = line.strip()
        if not line:
            continue
        try:
            rec = json.loads(line)
        except ValueError:
            continue
        if isinstance(rec, dict):
            out.append(rec)
    return out


def as_float(x: Any) -> float:
    """x as a float, NaN when it is not a number."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return math.nan
    return v


def _vec3(x: Any) -> tuple[float, float, float] | None:
    if not isinstance(x, list | tuple) or len(x) < 3:
        return None
    v = (as_float(x[0]), as_float(x[1]), as_float(x[2]))
    return v if all(math.isfinite(c) for c in v) else None


def _telemetry_rate_hz(config: dict[str, Any] | None) -> float:
    if isinstance(config, dict):
        for c in (config, config.get("config") or {}):
            r = ((c.get("flight") or {}) if isinstance(c, dict) else {}).get("telemetry_rate_hz")
            if isinstance(r, int | float) and r > 0:
                return float(r)
    return 10.0


def record_period_s(mission_t_s: FloatArray, nominal_s: float) -> float:
    """Wall time between records without a wall clock: while the mission clock runs at rate 1
    it advances by one record period per record, so the median of its positive steps is the
    period (robust to pauses, ramps and a late logger); ``nominal_s`` with too few steps."""
    d = np.diff(mission_t_s[np.isfinite(mission_t_s)])
    d = d[d > 1e-6]
    if len(d) < 20:
        return nominal_s
    return float(np.clip(np.median(d), nominal_s / 3.0, nominal_s * 3.0))


def parse_track(vehicle_id: str, records: list[dict[str, Any]], rate_hz: float = 10.0
                ) -> Track | None:
    """A Track from telemetry records of either shape (see the module doc); None if empty."""
    daemon_recs = [r for r in records if r.get("schema") == "reconfleet.telemetry/1"]
    recs = daemon_recs or records
    rows = []
    for k, r in enumerate(recs):
        pos = _vec3(r.get("pos_enu_m", r.get("pos_enu")))
        if pos is None:
            continue
        wall = r.get("t_daemon_unix", r.get("t_unix"))
        rows.append((k, as_float(wall), as_float(r.get("mission_time_s", r.get("t_s"))), pos,
                     bool(r.get("in_air", True)), as_float(r.get("tracking_error_m")),
                     as_float(r.get("battery_pct"))))
    if not rows:
        return None
    wall = np.array([r[1] for r in rows])
    if np.all(np.isfinite(wall)):
        t0 = float(wall[0])
        t = wall - t0
        t_unix0: float | None = t0
    else:
        t = np.array([r[0] for r in rows], dtype=float) * record_period_s(
            np.array([r[2] for r in rows]), 1.0 / rate_hz)
        t_unix0 = None
    return Track(vehicle_id, t, np.array([r[2] for r in rows]),
                 np.array([r[3] for r in rows], dtype=float), np.array([r[4] for r in rows]),
                 np.array([r[5] for r in rows]), np.array([r[6] for r in rows]), t_unix0)


def load_mission(mission_dir: str | Path) -> MissionData:
    """Read a mission directory. Raises ReportError when it is not one."""
    d = Path(mission_dir)
    if not d.is_dir():
        raise ReportError(d, "not a directory")
    tel_files = sorted(d.glob("telemetry-*.jsonl"))
    if not (d / "plan.json").exists() and not tel_files and not (d / "events.jsonl").exists():
        raise ReportError(d, "not a mission directory (no plan.json, telemetry or events.jsonl)")
    notes: list[str] = []
    plan, plan_error = None, None
    if (d / "plan.json").exists():
        from planner.errors import PlannerError
        from planner.io import read_plan

        try:
            plan = read_plan(d / "plan.json")
        except PlannerError as err:
            plan_error = str(err)
            notes.append(f"plan not usable: {err}")
    else:
        plan_error = "no plan.json"
        notes.append("no plan.json: planned trajectories not shown")
    config = _read_json(d / "config.json")
    rate = _telemetry_rate_hz(config)
    tracks: dict[str, Track] = {}
    for f in tel_files:
        vid = f.stem[len("telemetry-"):]
        tr = parse_track(vid, _read_jsonl(f), rate)
        if tr is not None:
            tracks[vid] = tr
    # one time axis for all vehicles: shift wall-clock tracks to the earliest first record
    starts = [tr.t_unix0 for tr in tracks.values() if tr.t_unix0 is not None]
    if starts and len(starts) == len(tracks):
        t0 = min(starts)
        for tr in tracks.values():
            assert tr.t_unix0 is not None
            tr.t_s = tr.t_s + (tr.t_unix0 - t0)
    elif tracks:
        notes.append("telemetry has no wall clock: time axis from the record index and the "
                     "record period seen in mission time (approximate)")
    if not tracks:
        notes.append("no telemetry recorded")
    caps = _read_json(d / "captures.json")
    captures = list(caps.get("captures") or []) if isinstance(caps, dict) else []
    summary = _read_json(d / "summary.json")
    if summary is None:
        notes.append("no summary.json: the mission did not finish (crash or still flying)")
    return MissionData(d, plan, plan_error, tracks, captures, _read_jsonl(d / "events.jsonl"),
                       summary if isinstance(summary, dict) else None,
                       _read_json(d / "state.json"), config if isinstance(config, dict) else None,
                       notes)


# ---- derived series -------------------------------------------------------------------------
def flown_separation(tracks: dict[str, Track], dt_s: float = SEPARATION_GRID_S
                     ) -> tuple[FloatArray, FloatArray]:
    """Minimum distance over airborne pairs against time: (t (m,), d_min_m (m,), NaN when fewer
    than two vehicles are in the air). Positions linearly interpolated on a dt_s grid; a vehicle
    counts as airborne at a grid time when its nearest record says in_air."""
    trs = [t for t in tracks.values() if len(t.t_s) > 1]
    if len(trs) < 2:
        return np.zeros(0), np.zeros(0)
    lo = min(float(t.t_s[0]) for t in trs)
    hi = max(float(t.t_s[-1]) for t in trs)
    grid = np.arange(lo, hi + dt_s / 2, dt_s)
    pos, air = [], []
    for t in trs:
        p = np.stack([np.interp(grid, t.t_s, t.pos_enu[:, k]) for k in range(3)], axis=1)
        idx = np.clip(np.searchsorted(t.t_s, grid), 0, len(t.t_s) - 1)
        eps = dt_s / 2  # the grid's float round-off must not drop the end points
        inside = (grid >= t.t_s[0] - eps) & (grid <= t.t_s[-1] + eps)
        pos.append(p)
        air.append(t.in_air[idx] & inside)
    d = np.full(len(grid), np.inf)
    for i in range(len(trs)):
        for j in range(i + 1, len(trs)):
            dij = np.linalg.norm(pos[i] - pos[j], axis=1)
            both = air[i] & air[j]
            d = np.where(both, np.minimum(d, dij), d)
    d[~np.isfinite(d)] = np.nan
    return grid, d


def planned_separation(plan: Plan, dt_s: float = PLAN_SAMPLE_S
                       ) -> tuple[FloatArray, FloatArray]:
    """Minimum pairwise distance of the plan's trajectories against mission time (a vehicle
    whose trajectory has ended holds its end point)."""
    vs = list(plan.vehicles)
    if len(vs) < 2:
        return np.zeros(0), np.zeros(0)
    t_end = max(float(v.trajectory.duration_s) for v in vs)
    t = np.arange(0.0, t_end + dt_s / 2, dt_s)
    pos = [v.trajectory.position(np.clip(t, 0.0, float(v.trajectory.duration_s))) for v in vs]
    d = np.full(len(t), np.inf)
    for i in range(len(vs)):
        for j in range(i + 1, len(vs)):
            d = np.minimum(d, np.linalg.norm(pos[i] - pos[j], axis=1))
    return t, d


def capture_points(captures: list[dict[str, Any]]) -> dict[str, dict[str, FloatArray]]:
    """Per vehicle: "planned" (k, 3) and "actual" (k', 3) ENU positions from the manifest."""
    out: dict[str, dict[str, list[tuple[float, float, float]]]] = {}
    for c in captures:
        vid = str(c.get("vehicle"))
        slot = out.setdefault(vid, {"planned": [], "actual": []})
        for kind in ("planned", "actual"):
            p = (as_float(c.get(f"{kind}_e_m")), as_float(c.get(f"{kind}_n_m")),
                 as_float(c.get(f"{kind}_u_m")))
            if all(math.isfinite(x) for x in p):
                slot[kind].append(p)
    return {vid: {k: np.asarray(v, dtype=float).reshape(-1, 3) for k, v in s.items()}
            for vid, s in out.items()}


# ---- RLM before / after -------------------------------------------------------------------
def rlm_before_after(data: MissionData) -> dict[str, Any]:
    """Loss maps before and after the mission (see the module doc). Returns a dict with ``ok``
    and, when ok, ``before``/``after`` (planner.recon.rlm.LossMap), coverage figures, ``n_views``,
    ``buildings`` (trimesh); otherwise ``reason``."""
    plan = data.plan
    if plan is None:
        return {"ok": False, "reason": data.plan_error or "no plan"}
    from planner.errors import PlannerError
    from planner.mission import build_recon
    from planner.recon import loss_map
    from planner.yardstick import plan_params, scene_of_plan

    try:
        params = plan_params(plan)
        scene = scene_of_plan(plan, params)
        samples, camera, _vis, recon = build_recon(scene, params)
    except (PlannerError, ValueError, OSError) as err:
        return {"ok": False, "reason": f"scene not available: {err}"}
    pts = np.asarray(samples.points)
    lo, hi = pts[:, :2].min(axis=0), pts[:, :2].max(axis=0)
    extent = np.array([lo, hi])
    before_h = np.asarray(recon.h_prime, dtype=float).copy()
    cov_before = float(recon.coverage_fraction())
    before = loss_map(samples, before_h, params.rlm, params.recon, camera.d_max_m, extent)
    n = 0
    source = "manifest"
    poses: list[tuple[FloatArray, float, float]] = []
    for c in data.captures:
        p = [as_float(c.get(f"actual_{k}_m")) for k in ("e", "n", "u")]
        if not all(math.isfinite(x) for x in p):
            p = [as_float(c.get(f"planned_{k}_m")) for k in ("e", "n", "u")]
        yaw = math.radians(as_float(c.get("heading_deg")))
        pitch = math.radians(as_float(c.get("gimbal_pitch_deg")))
        if all(math.isfinite(x) for x in [*p, yaw, pitch]):
            poses.append((np.asarray(p), yaw, pitch))
    if not poses and not data.captures:
        source = "plan (no capture manifest)"
        poses = [(np.asarray(c.pos_enu, dtype=float), float(c.yaw_rad),
                  float(c.gimbal_pitch_rad)) for v in plan.vehicles for c in v.captures]
    for pos, yaw, pitch in poses:
        recon.commit(pos, yaw, pitch)
        n += 1
    after = loss_map(samples, np.asarray(recon.h_prime, dtype=float), params.rlm, params.recon,
                     camera.d_max_m, extent)
    return {"ok": True, "before": before, "after": after, "coverage_before": cov_before,
            "coverage_after": float(recon.coverage_fraction()), "n_views": n,
            "source": source, "good_h": params.recon.good_h,
            "buildings": _buildings_of(scene)}


def _buildings_of(scene: Any) -> Any:
    b = scene.buildings_mesh  # a property of planner.scene.scene.Scene (a method in early versions)
    return b() if callable(b) else b


def scene_buildings(data: MissionData) -> Any | None:
    """The plan's buildings mesh for the trajectory views, or None."""
    if data.plan is None:
        return None
    from planner.errors import PlannerError
    from planner.yardstick import plan_params, scene_of_plan

    try:
        return _buildings_of(scene_of_plan(data.plan, plan_params(data.plan)))
    except (PlannerError, ValueError, OSError) as err:
        log.debug("no scene for the report: %s", err)
        return None
