"""Integration: `reconfleet fly` (a real process) flies a short synthetic plan on three simulated
vehicles with different homes, over real MAVSDK UDP on 127.0.0.1 (free ports, sim_helpers): the
cameras and gimbals over MAVSDK's camera and gimbal plugins, the mission directory's files. The
mission logic runs in virtual time in tests/test_vt_mission.py; a real process's signals in
tests/test_fly_freeze.py."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from planner.io import write_plan

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import QUICK_SIM, sim_for, synthetic_plan
from sim_helpers import BUSY_DEADMAN_STALL_S, GUARD_SCALE, free_base_port

ROOT = Path(__file__).resolve().parents[1]
#: a hang guard: ~45 s idle; the process's imports alone took over a minute beside busy loops
FLY_GUARD_S = GUARD_SCALE * 120.0
#: the oldest a heading sample at a trigger may be (telemetry at 10 Hz or more, plus slack)
HEADING_SAMPLE_AGE_S = 0.2


def _config(tmp: Path, base_port: int, n: int) -> Path:
    cfg = {
        "fleet": {"vehicles": [{"id": f"uav{i + 1}", "url": f"udpin://127.0.0.1:{base_port + i}",
                                "system_id": i + 1} for i in range(n)]},
        "flight": {"connect_timeout_s": 15.0, "pause_decel_s": 1.5,
                   "deadman_stall_s": BUSY_DEADMAN_STALL_S},
        "missions_dir": str(tmp / "missions"),
    }
    path = tmp / "fleet.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


@pytest.mark.slow
@pytest.mark.timeout(FLY_GUARD_S + 60.0)
def test_fly_cli_three_vehicles_all_land_all_captures(tmp_path: Path) -> None:
    plan = synthetic_plan(3, n_captures=3)
    plan_path = tmp_path / "synthetic.plan.json"
    write_plan(plan, plan_path)
    base = free_base_port(3)
    cfg = _config(tmp_path, base, 3)
    with sim_for(plan, base, params=QUICK_SIM) as sim:
        homes = [sim.vehicle(i + 1).spec.home for i in range(3)]
        assert len({(h.lat, h.lon) for h in homes}) == 3  # different homes and NED origins
        try:
            proc = subprocess.run(
                [sys.executable, "-m", "daemon.cli", "fly", str(plan_path), "-c", str(cfg)],
                cwd=tmp_path, capture_output=True, text=True, timeout=FLY_GUARD_S,
                env={**os.environ, "PYTHONPATH": str(ROOT)})
        except subprocess.TimeoutExpired as err:  # say where fly stood, not only that it hung
            tail = (err.stderr or b"")
            text = tail.decode(errors="replace") if isinstance(tail, bytes) else tail
            pytest.fail(f"fly did not end within {FLY_GUARD_S:.0f} s; its stderr ends:\n"
                        f"{text[-6000:]}")
        images = {f"uav{i + 1}": sim.vehicle(i + 1).true_state().images_captured
                  for i in range(3)}
        on_ground = [not sim.vehicle(i + 1).true_state().armed for i in range(3)]
        pitch = [sim.vehicle(i + 1).true_state().gimbal_pitch_rad for i in range(3)]
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert all(on_ground)
    (mdir,) = list((tmp_path / "missions").iterdir())
    for name in ("plan.json", "config.json", "events.jsonl", "state.json", "summary.json",
                 "captures.csv", "captures.json"):
        assert (mdir / name).exists(), name
    summary = json.loads((mdir / "summary.json").read_text())
    assert summary["success"] is True and summary["phase"] == "landed"
    # one summary format with the daemon's (daemon.service.fly_runner.flight_summary)
    assert (summary["outcome"], summary["final_state"]) == ("landed", "LANDED")
    assert summary["mission_id"] == mdir.name and summary["error"] is None
    assert summary["captures_taken"] == summary["captures_planned"] == 9
    assert summary["min_separation_m"] > 15.0
    assert summary["tracking_rms_m_overall"] <= 1.0
    assert all(v <= 1.0 for v in summary["tracking_rms_m"].values())
    assert summary["capture_error_p95_m"] <= 1.5
    rows = list(csv.DictReader((mdir / "captures.csv").open()))
    by_id = {v.id: v for v in plan.vehicles}
    assert len(rows) == 9
    assert {r["vehicle"] for r in rows} == {"uav1", "uav2", "uav3"}
    assert all(r["virtual"] == "False" and r["camera_result"] == "ok" for r in rows)
    assert images == {"uav1": 3, "uav2": 3, "uav3": 3}  # the cameras really fired
    assert np.allclose(pitch, -0.5, atol=0.02)  # the gimbals were pointed as planned
    for r in rows:
        planned = np.array([float(r[k]) for k in ("planned_e_m", "planned_n_m", "planned_u_m")])
        actual = np.array([float(r[k]) for k in ("actual_e_m", "actual_n_m", "actual_u_m")])
        assert np.linalg.norm(planned - actual) == pytest.approx(float(r["position_error_m"]))
        assert abs(float(r["mission_time_s"]) - float(r["planned_time_s"])) < 0.2
        assert abs(float(r["actual_lat"]) - float(r["planned_lat"])) < 3e-5
        # the heading read at the trigger against the plan's yaw over the instants it may
        # stand for (the planned and the fired time, and the telemetry sample's age): a
        # trigger late on a loaded machine in a fast turn reads a heading the plan has
        # moved on to, which is tracking, not an error of the heading (load-proof bound)
        traj = by_id[r["vehicle"]].trajectory
        t_pl, t_fired = float(r["planned_time_s"]), float(r["mission_time_s"])
        ts = np.linspace(min(t_pl, t_fired) - HEADING_SAMPLE_AGE_S,
                         max(t_pl, t_fired) + HEADING_SAMPLE_AGE_S, 41)
        ts = np.clip(ts, 0.0, traj.duration_s)
        yaw_plan_deg = np.degrees(np.asarray(traj.yaw(ts), dtype=np.float64))
        dh = (float(r["heading_deg"]) - yaw_plan_deg + 180.0) % 360.0 - 180.0
        assert float(np.abs(dh).min()) < 20.0, (r, yaw_plan_deg[[0, -1]])
    flown = plan.vehicles[0].trajectory.duration_s
    tel = (mdir / "telemetry-uav1.jsonl").read_text().splitlines()
    assert len(tel) >= 8 * flown  # 10 Hz over the whole flight
    rec = json.loads(tel[len(tel) // 2])
    assert {"pos_enu", "lat", "flight_mode", "battery_pct", "t_s"} <= set(rec)
    kinds = [json.loads(line)["kind"] for line in (mdir / "events.jsonl").read_text().splitlines()]
    for k in ("connected", "preflight_ok", "takeoff", "offboard", "clock_started",
              "plan_complete", "landed"):
        assert k in kinds, k
    assert json.loads((mdir / "state.json").read_text())["state"] == "landed"
    # fly writes the mission report at the end unless --no-report (daemon.cli.fly)
    assert f"reconfleet fly: report {mdir / 'report.png'}" in proc.stderr.replace("\n", "")
    assert (mdir / "report.png").read_bytes().startswith(b"\x89PNG")
