"""Mission directories: summary figures from telemetry, atomic files, unfinished missions."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from daemon.config import ReconfleetConfig
from daemon.service import MissionLog, TelemetryStats, jerk_energy, unfinished_missions


def test_jerk_energy_of_known_motion() -> None:
    # v(t) = (c t^2 / 2, 0, 0) -> jerk = c; integral of c^2 over T = c^2 T
    c, T = 0.8, 20.0
    t = np.arange(0.0, T + 1e-9, 0.1)
    v = np.stack([0.5 * c * t**2, 0 * t, 0 * t], axis=1)
    assert jerk_energy(t, v) == pytest.approx(c * c * T, rel=0.02)
    # constant velocity: no jerk; too few samples: 0
    assert jerk_energy(t, np.ones((t.size, 3))) == pytest.approx(0.0, abs=1e-9)
    assert jerk_energy(t[:3], v[:3]) == 0.0
    with pytest.raises(ValueError):
        jerk_energy(t, v[:, :2])


@settings(max_examples=30, deadline=None)
@given(st.floats(0.1, 5.0), st.floats(0.0, 6.3))
def test_jerk_energy_is_rotation_invariant(c: float, angle: float) -> None:
    t = np.arange(0.0, 10.0, 0.1)
    a = 0.5 * c * t**2
    v1 = np.stack([a, 0 * t, 0 * t], axis=1)
    v2 = np.stack([a * math.cos(angle), a * math.sin(angle), 0 * t], axis=1)
    assert jerk_energy(t, v1) == pytest.approx(jerk_energy(t, v2), rel=1e-6)


def test_stats_length_and_separation() -> None:
    s = TelemetryStats()
    for k in range(11):
        s.add(k * 0.1, {
            "a": {"pos_enu": [k * 1.0, 0, 10], "vel_enu": [10, 0, 0], "in_air": True},
            "b": {"pos_enu": [k * 1.0, 20 - k, 10], "vel_enu": [10, -10, 0], "in_air": True},
            "c": {"pos_enu": [0, 0, 0], "vel_enu": [0, 0, 0], "in_air": False},
        })
    out = s.summary()
    assert out["vehicles"]["a"]["flown_length_m"] == pytest.approx(10.0)
    assert out["vehicles"]["b"]["flown_length_m"] == pytest.approx(10 * math.sqrt(2), abs=1e-3)
    assert out["vehicles"]["c"]["flown_length_m"] == 0.0
    assert out["min_separation_m"] == pytest.approx(10.0)  # c on the ground is not counted
    assert sorted(out["min_separation_pair"]) == ["a", "b"]
    assert out["min_separation_t_s"] == pytest.approx(1.0)
    assert TelemetryStats().summary()["min_separation_m"] is None


def test_mission_log_files_and_unfinished(tmp_path: Path) -> None:
    plan = tmp_path / "plan.json"
    plan.write_text('{"schema": "reconfleet.plan/1"}')
    cfg = ReconfleetConfig.model_validate({"zenoh": {"security": {
        "users_file": "u.txt", "operators": ["op"], "password": "s3cret-pw", "user": "d"}}})
    ml = MissionLog.create(tmp_path / "missions", "default", {"config": cfg.redacted()}, plan)
    d = ml.directory
    assert (d / "plan.json").read_text() == plan.read_text()
    snap = (d / "config.json").read_text()
    assert "s3cret-pw" not in snap and "**********" in snap
    ml.event({"kind": "state", "message": "x"})
    ml.state("EXECUTING", 12.5)
    ml.recorder.flush()
    assert (d / "events.jsonl").read_text().count("\n") == 1
    assert json.loads((d / "state.json").read_text())["state"] == "executing"
    # not finished: reported, with the state and the mission time
    unf = unfinished_missions(tmp_path / "missions")
    assert len(unf) == 1 and unf[0]["state"] == "EXECUTING"
    assert unf[0]["mission_time_s"] == 12.5 and unf[0]["mission_id"] == d.name
    for k in range(20):
        ml.telemetry(k * 0.1, {"a": {"pos_enu": [k, 0, 5], "vel_enu": [1, 0, 0]}},
                     [{"vehicle_id": "a", "t_s": k * 0.1}])
    # the terminal state, then a periodic write that was still queued: the terminal one stays
    ml.state("LANDED", 19.0, final=True)
    ml.state("RETURNING", 18.0)
    assert json.loads((d / "state.json").read_text())["state"] == "landed"
    summary = ml.finish({"outcome": "landed"})
    assert summary["outcome"] == "landed" and summary["flown_length_m"] == pytest.approx(19.0)
    on_disk = json.loads((d / "summary.json").read_text())
    assert on_disk["schema"] == "reconfleet.summary/1" and on_disk["flown_length_m"] == 19.0
    assert (d / "telemetry-a.jsonl").read_text().count("\n") == 20
    assert unfinished_missions(tmp_path / "missions") == []
    # after the summary the mission's last state change is still recorded, until close
    ml.event({"kind": "state", "message": "RETURNING -> LANDED"})
    ml.close()
    ml.event({"kind": "command", "message": "after the close"})
    lines = (d / "events.jsonl").read_text().splitlines()
    assert [json.loads(x)["message"] for x in lines] == ["x", "RETURNING -> LANDED"]
    assert not list(d.glob(".*tmp*"))  # no temporary files left behind
