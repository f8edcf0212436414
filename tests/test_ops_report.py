"""The mission report (daemon.reports.report, daemon.reports.fig_report, ``reconfleet report``)."""

from __future__ import annotations

import base64
import json
import math
import re
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ops_helpers import PY, REPO, child_env, fly_tiny_mission

from daemon.reports import (
    REPORT_HTML,
    ReportError,
    build_report,
    flown_separation,
    load_mission,
    parse_track,
    planned_separation,
    summary_figures,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _write_jsonl(path: Path, records: list[dict[str, Any]]) -> None:
    path.write_text("".join(json.dumps(r) + "\n" for r in records))


def _fleet_records(vid: str, xs: np.ndarray, y: float, rate_hz: float = 10.0,
                   in_air: bool = True) -> list[dict[str, Any]]:
    """Records in FleetMission's shape (no wall clock)."""
    return [{"vehicle_id": vid, "t_s": k / rate_hz, "phase": "executing",
             "pos_enu": [float(x), y, 10.0], "vel_enu": [1.0, 0.0, 0.0], "in_air": in_air,
             "tracking_error_m": 0.1 * (k % 5), "battery_pct": 100.0 - 0.01 * k}
            for k, x in enumerate(xs)]


def test_parse_track_prefers_daemon_records_and_uses_their_wall_clock() -> None:
    fleet = _fleet_records("uav1", np.arange(5.0), 0.0)
    daemon = [{"schema": "reconfleet.telemetry/1", "vehicle_id": "uav1",
               "t_daemon_unix": 1000.0 + 0.5 * k, "mission_time_s": 0.5 * k,
               "pos_enu_m": [100.0 + k, 0.0, 10.0], "in_air": True,
               "tracking_error_m": None, "battery_pct": 90.0} for k in range(4)]
    mixed = [r for pair in zip(fleet, daemon, strict=False) for r in pair]
    tr = parse_track("uav1", mixed)
    assert tr is not None
    assert tr.pos_enu[:, 0].tolist() == [100.0, 101.0, 102.0, 103.0]
    assert tr.t_s.tolist() == [0.0, 0.5, 1.0, 1.5]
    assert np.isnan(tr.tracking_error_m).all()
    only_fleet = parse_track("uav1", fleet, rate_hz=10.0)
    assert only_fleet is not None
    assert np.allclose(only_fleet.t_s, np.arange(5) / 10.0)
    assert parse_track("uav1", [{"vehicle_id": "uav1", "pos_enu": None}]) is None


def test_flown_separation_matches_a_direct_computation() -> None:
    rng = np.random.default_rng(3)
    n = 200
    paths = {f"uav{i}": rng.normal(0, 5, (n, 3)).cumsum(axis=0) * 0.1 + [10.0 * i, 0, 10]
             for i in range(3)}
    recs = {vid: [{"vehicle_id": vid, "t_s": k / 10, "pos_enu": p[k].tolist(), "in_air": True}
                  for k in range(n)] for vid, p in paths.items()}
    tracks = {vid: parse_track(vid, r) for vid, r in recs.items()}
    t, d = flown_separation({k: v for k, v in tracks.items() if v is not None}, dt_s=0.1)
    ref = np.min([np.linalg.norm(paths[a] - paths[b], axis=1)
                  for a, b in (("uav0", "uav1"), ("uav0", "uav2"), ("uav1", "uav2"))], axis=0)
    assert len(t) == n
    assert np.allclose(d, ref, atol=1e-9)


def test_flown_separation_ignores_vehicles_on_the_ground() -> None:
    a = parse_track("a", _fleet_records("a", np.zeros(20), 0.0, in_air=True))
    b = parse_track("b", _fleet_records("b", np.zeros(20), 1.0, in_air=False))
    assert a is not None and b is not None
    _, d = flown_separation({"a": a, "b": b})
    assert np.isnan(d).all()


def test_not_a_mission_directory_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ReportError, match="not a mission directory"):
        load_mission(tmp_path)
    with pytest.raises(ReportError, match="not a directory"):
        load_mission(tmp_path / "missing")
    r = subprocess.run([PY, "-m", "daemon.cli", "report", str(tmp_path / "missing")],
                       capture_output=True, text=True, cwd=REPO, env=child_env(), timeout=300)
    assert r.returncode == 2
    assert "missing: not a directory" in r.stderr


def test_partial_directory_gets_a_report_that_says_what_is_missing(tmp_path: Path) -> None:
    d = tmp_path / "20260101T000000Z-crashed"
    d.mkdir()
    _write_jsonl(d / "events.jsonl", [{"kind": "phase", "message": "phase idle -> connecting"}])
    _write_jsonl(d / "telemetry-uav1.jsonl", _fleet_records("uav1", np.linspace(0, 9, 30), 0))
    with (d / "telemetry-uav1.jsonl").open("a") as f:
        f.write('{"vehicle_id": "uav1", "t_s": 3.0, "pos_e')  # torn last line (a crash)
    png = build_report(d)
    assert png.read_bytes().startswith(PNG_MAGIC)
    data = load_mission(d)
    assert any("no summary.json" in n for n in data.notes)
    assert any("no plan.json" in n for n in data.notes)
    rows = dict(summary_figures(data))
    assert rows["outcome"].endswith("(unfinished)")
    html = (d / REPORT_HTML).read_text()
    assert "no summary.json" in html


def test_rlm_before_and_after_from_a_real_plan(tmp_path: Path) -> None:
    """A plan of the demo scene (real planner, one round) and a manifest of its captures: the
    RLM after the captures has less loss, and the coverage figures appear in the report."""
    from planner.io import write_plan
    from planner.mission import plan_mission
    from planner.params import PlannerParams
    from planner.scene import build_scene, default_launch_points

    params = PlannerParams.model_validate({"search": {"max_rounds": 1}})
    plan = plan_mission(build_scene("demo"), params, 2, default_launch_points("demo", 2), 0,
                        None)
    d = tmp_path / "20260101T000000Z-planonly"
    d.mkdir()
    write_plan(plan, d / "plan.json")
    caps = [{"index": k, "vehicle": v.id, "actual_e_m": float(c.pos_enu[0]),
             "actual_n_m": float(c.pos_enu[1]), "actual_u_m": float(c.pos_enu[2]),
             "heading_deg": math.degrees(c.yaw_rad),
             "gimbal_pitch_deg": math.degrees(c.gimbal_pitch_rad)}
            for v in plan.vehicles for k, c in enumerate(v.captures)]
    (d / "captures.json").write_text(json.dumps({"schema": "reconfleet.captures/1",
                                                 "captures": caps}))
    from daemon.reports import rlm_before_after

    rl = rlm_before_after(load_mission(d))
    assert rl["ok"], rl
    assert rl["n_views"] == len(caps) > 0
    assert rl["after"].values.sum() < rl["before"].values.sum()
    assert rl["coverage_after"] >= rl["coverage_before"]
    build_report(d)
    html = (d / REPORT_HTML).read_text()
    assert "coverage before/after" in html
    ts, ds = planned_separation(plan)
    assert len(ts) and float(ds.min()) >= params.safety.d_safe_m - 1e-6


@pytest.fixture(scope="module")
def recorded_mission(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real mission directory: two simulated vehicles fly a tiny plan (about 30 s)."""
    return fly_tiny_mission(tmp_path_factory.mktemp("missions"), n=2)


@pytest.mark.slow
def test_report_of_a_recorded_flight(recorded_mission: Path) -> None:
    r = subprocess.run([PY, "-m", "daemon.cli", "report", str(recorded_mission)],
                       capture_output=True, text=True, cwd=REPO, env=child_env(), timeout=300)
    assert r.returncode == 0, r.stderr
    png = recorded_mission / "report.png"
    assert f"wrote {png}" in r.stdout
    data = png.read_bytes()
    assert data.startswith(PNG_MAGIC) and 30_000 < len(data) < 500_000
    html = (recorded_mission / REPORT_HTML).read_text()
    m = re.search(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', html)
    assert m is not None and base64.b64decode(m.group(1)) == data
    for vid in ("uav1", "uav2"):
        assert f"<td>{vid}</td>" in html
    md = load_mission(recorded_mission)
    assert set(md.tracks) == {"uav1", "uav2"}
    rows = dict(summary_figures(md))
    assert rows["outcome"] == "landed"
    assert rows["captures taken/planned"] == "4 / 4"
    # flown separation: the launch points are 20 m apart, the squares 6 m wide
    sep = float(rows["min separation flown"].split()[0])
    assert 10.0 < sep < 21.0
    rms = float(rows["tracking RMS/p95/max"].split("/")[0])
    assert 0.0 < rms < 1.5
    # the flown track really went round the square (6 m north of the start)
    tr = md.tracks["uav1"]
    assert tr.pos_enu[:, 1].max() > -5.0 + 5.0
