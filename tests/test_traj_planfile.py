"""The plan file: round trip, atomic writes, and a clear error for each malformed file."""

from __future__ import annotations

import copy
import json
import math
import os
import stat
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from planner.errors import PlanFileError
from planner.io import (
    SCHEMA,
    Plan,
    VehiclePlan,
    capture_at,
    plan_params_dict,
    read_plan,
    write_plan,
)
from planner.params import GeoOrigin, PlannerParams
from planner.traj import min_jerk_through


def make_plan() -> Plan:
    params = PlannerParams()
    vehicles = []
    for i in range(2):
        launch = np.array([10.0 * i, 0.0, 0.0])
        start = launch + np.array([0.0, 0.0, 10.0 + 3 * i])
        wp = start + np.array([[0.0, 0, 0], [20, 5, 5], [30, 25, 8], [0, 0, 0]])
        tr = min_jerk_through(wp, yaw_rad=[0.0, 1.0, 2.5, 0.0], limits=params.limits)
        kt = tr.knot_times_s()
        caps = [capture_at(tr, t, -0.6) for t in kt[1:-1]]
        vehicles.append(VehiclePlan(f"uav{i + 1}", launch, tr, caps))
    return Plan(GeoOrigin(), "/data/scene.obj", "ab" * 32, plan_params_dict(params, j_ref=16.0),
                vehicles, {"n_views": 4, "coverage": 0.93}, "demo")


def test_round_trip(tmp_path: Path) -> None:
    plan = make_plan()
    path = write_plan(plan, tmp_path / "plan.json")
    d = json.loads(path.read_text())
    assert d["schema"] == SCHEMA == "reconfleet.plan/1"
    assert d["frame"] == {"type": "ENU", "origin": {"lat": 47.397742, "lon": 8.545594,
                                                    "alt": 489.4}}
    assert set(d["vehicles"][0]) >= {"id", "launch", "trajectory", "captures"}
    seg = d["vehicles"][0]["trajectory"]["segments"][0]
    assert set(seg) == {"t0", "T", "x", "y", "z", "yaw"} and len(seg["x"]) == 6
    assert set(d["vehicles"][0]["captures"][0]) == {"t", "position", "yaw", "gimbal_pitch"}
    assert d["params"]["derived"]["d_max_m"] == pytest.approx(PlannerParams().camera.d_max_m)
    assert d["params"]["camera"]["hfov_deg"] == 73.7 and d["params"]["seed"] == 0
    back = read_plan(path)
    assert back.path == str(path) and back.scene_name == "demo"
    assert back.planner_params() == PlannerParams()
    for a, b in zip(plan.vehicles, back.vehicles, strict=True):
        assert a.id == b.id and np.array_equal(a.launch_enu, b.launch_enu)
        assert np.array_equal(a.trajectory.coeffs, b.trajectory.coeffs)
        assert [c.t_s for c in a.captures] == [c.t_s for c in b.captures]
    assert back.metrics == plan.metrics and back.max_time_s == plan.max_time_s
    # deterministic bytes
    again = write_plan(back, tmp_path / "again.json")
    assert again.read_bytes() == path.read_bytes()


def _write_dict(tmp_path: Path, d: Any, name: str = "bad.json") -> Path:
    p = tmp_path / name
    p.write_text(json.dumps(d))
    return p


def _mutations() -> dict[str, tuple[Callable[[dict[str, Any]], None], str]]:
    def seg(d: dict[str, Any], k: int = 1) -> dict[str, Any]:
        s: dict[str, Any] = d["vehicles"][0]["trajectory"]["segments"][k]
        return s

    def set_(path: list[Any], value: Any) -> Callable[[dict[str, Any]], None]:
        def f(d: dict[str, Any]) -> None:
            obj = d
            for k in path[:-1]:
                obj = obj[k]
            obj[path[-1]] = value
        return f

    def velocity_jump(d: dict[str, Any]) -> None:
        s = seg(d)  # +0.5 m/s at the start of segment 1, its end position unchanged
        s["y"][1] += 0.5
        s["y"][2] -= 0.5 / s["T"]

    return {
        "wrong schema": (set_(["schema"], "reconfleet.plan/2"), "schema"),
        "missing vehicles": (lambda d: d.pop("vehicles"), "missing 'vehicles'"),
        "frame type": (set_(["frame", "type"], "NED"), "frame.type"),
        "bad latitude": (set_(["frame", "origin", "lat"], 123.0), "frame.origin"),
        "non-contiguous": (lambda d: seg(d).__setitem__("t0", seg(d)["t0"] + 0.5),
                           "not contiguous"),
        "not from zero": (lambda d: [s.__setitem__("t0", s["t0"] + 1.0)
                                     for s in d["vehicles"][0]["trajectory"]["segments"]],
                          "start at t = 0"),
        "coefficient count": (lambda d: seg(d)["z"].pop(),
                              "vehicles[0].trajectory: segment 1: 'z'"),
        "non-number": (lambda d: seg(d)["x"].__setitem__(2, "1.0"), "non-number"),
        "zero duration": (lambda d: seg(d, 0).__setitem__("T", 0.0), "> 0"),
        "position jump": (lambda d: seg(d)["x"].__setitem__(0, seg(d)["x"][0] + 1.0),
                          "position/yaw jumps"),
        "velocity jump": (velocity_jump, "velocity jumps by 0.5"),
        "duplicate id": (lambda d: d["vehicles"][1].__setitem__("id", "uav1"), "duplicate id"),
        "bad id": (lambda d: d["vehicles"][1].__setitem__("id", "uav 1!"), "vehicles[1].id"),
        "launch": (lambda d: d["vehicles"][0].__setitem__("launch", [0, 0]),
                   "vehicles[0].launch"),
        "capture time": (lambda d: d["vehicles"][0]["captures"][0].__setitem__("t", 1e6),
                         "captures[0].t"),
        "capture off path": (lambda d: d["vehicles"][0]["captures"][1]["position"]
                             .__setitem__(0, 99.0), "captures[1].position"),
        "gimbal": (lambda d: d["vehicles"][0]["captures"][0].__setitem__("gimbal_pitch", -3.0),
                   "gimbal_pitch"),
        "params type": (set_(["params"], []), "params"),
        "empty segments": (set_(["vehicles", 0, "trajectory", "segments"], []), "empty"),
    }


@pytest.mark.parametrize("case", list(_mutations()))
def test_each_malformed_file_is_named(tmp_path: Path, case: str) -> None:
    good = make_plan().to_dict()
    d = json.loads(json.dumps(good))
    mutate, expected = _mutations()[case]
    mutate(d)
    p = _write_dict(tmp_path, d)
    with pytest.raises(PlanFileError) as ei:
        read_plan(p)
    assert ei.value.path == str(p)
    assert str(p) in str(ei.value)
    assert expected in str(ei.value), str(ei.value)


def test_file_level_errors(tmp_path: Path) -> None:
    with pytest.raises(PlanFileError, match="no such file"):
        read_plan(tmp_path / "missing.json")
    (tmp_path / "junk.json").write_text("{not json")
    with pytest.raises(PlanFileError, match=r"not valid JSON \(line 1"):
        read_plan(tmp_path / "junk.json")
    (tmp_path / "nan.json").write_text('{"schema": NaN}')
    with pytest.raises(PlanFileError, match="NaN is not allowed"):
        read_plan(tmp_path / "nan.json")
    (tmp_path / "bin.json").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(PlanFileError, match="UTF-8"):
        read_plan(tmp_path / "bin.json")
    with pytest.raises(PlanFileError, match="directory"):
        read_plan(tmp_path)
    (tmp_path / "list.json").write_text("[]")
    with pytest.raises(PlanFileError, match="expected an object"):
        read_plan(tmp_path / "list.json")


def test_write_is_atomic_and_never_clobbers_on_error(tmp_path: Path) -> None:
    target = tmp_path / "plan.json"
    write_plan(make_plan(), target)
    before = target.read_bytes()
    bad = make_plan()
    bad.metrics["coverage"] = math.nan
    with pytest.raises(PlanFileError, match="cannot serialise"):
        write_plan(bad, target)
    bad = make_plan()
    bad.metrics["obj"] = object()
    with pytest.raises(PlanFileError, match="cannot serialise"):
        write_plan(bad, target)
    bad = copy.deepcopy(make_plan())
    bad.vehicles[1].id = bad.vehicles[0].id
    with pytest.raises(PlanFileError, match="duplicate id"):
        write_plan(bad, target)
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.json"]  # no temp files left
    with pytest.raises(PlanFileError, match="does not exist"):
        write_plan(make_plan(), tmp_path / "nope" / "plan.json")
    # a new plan gets the usual 0666 & ~umask (not mkstemp's 0600); a replaced one keeps its mode
    mode = stat.S_IMODE(target.stat().st_mode)
    umask = os.umask(0)
    os.umask(umask)
    assert mode == 0o666 & ~umask
    os.chmod(target, 0o640)
    write_plan(make_plan(), target)
    assert stat.S_IMODE(target.stat().st_mode) == 0o640
    # numpy scalars in metrics are fine
    ok = make_plan()
    ok.metrics["max_speed_mps"] = np.float64(4.5)
    write_plan(ok, target)
    assert read_plan(target).metrics["max_speed_mps"] == 4.5


def test_planner_params_error_names_the_file(tmp_path: Path) -> None:
    plan = make_plan()
    plan.params = {**plan.params, "limits": {"v_xy_mps": -1}}
    p = write_plan(plan, tmp_path / "p.json")
    back = read_plan(p)
    with pytest.raises(PlanFileError, match=r"p\.json: params: limits"):
        back.planner_params()
