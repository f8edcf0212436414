"""planner.mission.outer_loop, planner.yardstick.evaluate, planner.io.export and the plan commands
on the demo scene."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from search_helpers import demo_plan, demo_scene, small_params

from daemon.cli import main
from planner.errors import PlanningError, SceneError
from planner.io import export_plan, plan_to_json, read_plan, write_plan
from planner.mission import min_clearance, min_separation_fleet, plan_mission, safe_space
from planner.params import PlannerParams
from planner.yardstick import METRIC_KEYS, evaluate_plan

#: a hang guard, not a bound: planning is CPU only (the TSP-baseline test: 298 s in a 5-worker
#: suite at load ~20, against the default guard of 300 s)
pytestmark = pytest.mark.timeout(900)


def test_demo_plan_for_three_vehicles_is_valid():
    plan = demo_plan()
    params = plan.planner_params()
    sf = params.safety
    assert len(plan.vehicles) == 3
    assert plan.metrics["valid"] and plan.metrics["reasons"] == []
    trs = [v.trajectory for v in plan.vehicles]
    d, _, _, _ = min_separation_fleet(trs)
    assert d >= sf.d_safe_m
    # the planner keeps the flight monitor's pause margin too (SafetyParams.planned_separation_m)
    assert d >= sf.planned_separation_m
    space = safe_space(demo_scene(), params)
    for i, v in enumerate(plan.vehicles):
        tr = v.trajectory
        assert tr.start_s == 0.0
        assert min_clearance(tr, space.clearance_m, space.error_bound_m)[0] >= sf.d_clear_m
        assert tr.check_limits(params.limits) == []
        start, end = tr.state_at(0.0), tr.end_state()
        up = sf.start_alt_m + i * sf.launch_stagger_m
        expect = np.asarray(v.launch_enu) + np.array([0.0, 0.0, up])
        for st in (start, end):
            assert np.allclose(st.pos_enu, expect, atol=1e-6)
            assert np.allclose(st.vel_enu, 0.0, atol=1e-6)
            assert np.allclose(st.acc_enu, 0.0, atol=1e-6)
        assert v.captures
        for c in v.captures:
            assert np.linalg.norm(tr.position(c.t_s) - c.pos_enu) < 1e-6
            dyaw = (float(tr.yaw(c.t_s)) - c.yaw_rad + math.pi) % (2 * math.pi) - math.pi
            assert abs(dyaw) < 1e-6
            assert -math.pi / 2 - 1e-9 <= c.gimbal_pitch_rad <= 0.0
    for k in METRIC_KEYS:
        assert k in plan.metrics
    assert plan.metrics["coverage"] > 0.0


def test_seeded_plan_is_reproducible_and_reports_progress():
    seen: list[dict] = []
    a = plan_mission(demo_scene(), small_params(), 3, None, 7, seen.append)
    assert plan_to_json(a) == plan_to_json(demo_plan()) or _same_but_time(a, demo_plan())
    assert seen and {"round", "coverage", "mean_h", "elapsed_s", "n_views", "message"} <= set(
        seen[-1])
    assert seen[-1]["n_views"] == a.metrics["n_views"]


def _same_but_time(a, b) -> bool:
    da, db = json.loads(plan_to_json(a)), json.loads(plan_to_json(b))
    da["metrics"].pop("planning_time_s")
    db["metrics"].pop("planning_time_s")
    return da == db


def test_evaluate_recomputes_the_metrics(tmp_path, capsys):
    plan = demo_plan()
    path = write_plan(plan, tmp_path / "p.json")
    m = evaluate_plan(read_plan(path))
    assert m["valid"], m["reasons"]
    assert m["n_views"] == plan.metrics["n_views"]
    assert math.isclose(m["coverage"], plan.metrics["coverage"], abs_tol=1e-9)
    assert math.isclose(m["mean_h"], plan.metrics["mean_h"], rel_tol=1e-6)
    assert math.isclose(m["min_separation_m"], plan.metrics["min_separation_m"], rel_tol=1e-6)
    # the same plan judged with a larger d_safe is invalid, and the CLI says so with exit 1
    d = json.loads(path.read_text())
    d["params"]["safety"]["d_safe_m"] = 40.0
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(d))
    assert main(["evaluate", str(bad), "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert set(METRIC_KEYS) <= set(out)
    assert not out["valid"] and any("d_safe" in r for r in out["reasons"])
    # the yardstick (issue 13): held-out coverage and energy in Wh, per vehicle
    from planner.energy import EnergyParams
    from planner.yardstick import YARDSTICK_KEYS

    assert set(YARDSTICK_KEYS) <= set(out)
    assert 0.0 < out["coverage_h16"] <= out["coverage_h12"] <= out["coverage_h8"] <= 1.0
    from planner.scene import sample_surface

    planner_n = len(sample_surface(demo_scene(), PlannerParams().sampling))
    assert out["n_holdout_samples"] > 2.5 * planner_n  # 1 per m^2 against 0.35
    assert out["energy_wh"] == pytest.approx(sum(out["energy_wh_per_vehicle"]))
    assert out["battery_fraction_per_vehicle"] == pytest.approx(
        [e / EnergyParams().usable_wh for e in out["energy_wh_per_vehicle"]])
    assert len(out["time_per_vehicle_s"]) == len(plan.vehicles)


def test_export_files_are_valid_json_with_the_right_structure(tmp_path):
    plan = demo_plan()
    qgc = export_plan(plan, "qgc", tmp_path / "qgc")
    assert [p.name for p in qgc] == ["uav1.plan", "uav2.plan", "uav3.plan"]
    for p, v in zip(qgc, plan.vehicles, strict=True):
        d = json.loads(p.read_text())
        assert d["fileType"] == "Plan" and d["mission"]["version"] == 2
        items = d["mission"]["items"]
        cmds = [it["command"] for it in items]
        assert cmds[0] == 22 and cmds[-1] == 21
        assert cmds.count(2000) == len(v.captures) and cmds.count(205) == len(v.captures)
        assert 16 in cmds and 178 in cmds
        assert all(it["type"] == "SimpleItem" and len(it["params"]) == 7 for it in items)
        home = d["mission"]["plannedHomePosition"]
        assert abs(home[0] - plan.origin.lat) < 0.01 and abs(home[1] - plan.origin.lon) < 0.01
    geo = export_plan(plan, "geojson", tmp_path / "geo")
    lines = json.loads(geo[0].read_text())
    points = json.loads(geo[1].read_text())
    assert lines["type"] == points["type"] == "FeatureCollection"
    assert [f["geometry"]["type"] for f in lines["features"]] == ["LineString"] * 3
    assert len(points["features"]) == plan.metrics["n_views"]
    lon, lat, _ = points["features"][0]["geometry"]["coordinates"]
    assert abs(lat - plan.origin.lat) < 0.01 and abs(lon - plan.origin.lon) < 0.01


def test_no_safe_candidates_is_a_scene_error():
    p = PlannerParams()
    p = p.model_copy(update={"safety": p.safety.model_copy(update={"d_clear_m": 80.0})})
    with pytest.raises(SceneError, match="no safe candidate"):
        plan_mission(demo_scene(), p, 1, None, 0, None)


def test_launch_point_inside_a_building_is_a_scene_error():
    scene = demo_scene()
    space = safe_space(scene, PlannerParams())
    centres = [body.bounds.mean(axis=0) for body in scene.buildings_mesh.split(
        only_watertight=False)]
    c = next(c for c in centres if space.inside(np.array([[c[0], c[1], 0.5]]))[0])
    launch = np.array([[c[0], c[1], 0.0]])
    with pytest.raises(SceneError, match="inside a building"):
        plan_mission(scene, small_params(), 1, launch, 0, None)


def test_impossible_limit_gives_a_planning_error():
    p = small_params()
    p = p.model_copy(update={"limits": p.limits.model_copy(update={"a_max_mps2": 0.001})})
    with pytest.raises(PlanningError):
        plan_mission(demo_scene(), p, 1, None, 0, None)


def test_cli_plan_show_and_refusal(tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("planner:\n  search:\n    max_rounds: 1\n    mission_time_budget_s: 20\n")
    out = tmp_path / "plan.json"
    # one round cannot reach the coverage target: written, valid, marked incomplete, exit 3
    assert main(["plan", "demo", "-c", str(cfg), "--uavs", "2", "--seed", "3", "-o", str(out),
                 "--quiet"]) == 3
    plan = read_plan(out)
    assert len(plan.vehicles) == 2 and plan.metrics["valid"]
    assert plan.completion is not None and not plan.completion.complete
    png = tmp_path / "p.png"
    assert main(["show", str(out), "-o", str(png)]) == 0
    assert png.stat().st_size > 10000
    # bad input: an unknown scene gives a one-line error (exit 2) and writes nothing
    assert main(["plan", "nosuchscene", "-o", str(tmp_path / "x.json"), "--quiet"]) == 2
    assert not (tmp_path / "x.json").exists()


def test_oblique_baseline_plan(tmp_path):
    from planner.baselines import oblique_plan

    plan = oblique_plan(demo_scene(), PlannerParams(), 3)
    path = write_plan(plan, tmp_path / "o.json")
    back = read_plan(path)
    assert len(back.vehicles) == 3
    assert back.metrics["n_views"] > 100 and back.metrics["coverage"] > 0.2
    # the pieces overlap in space (five passes over one area): without the waits at the start
    # points two vehicles came 0.66 m apart; now the plan is valid, recomputed from the file
    m = evaluate_plan(back)
    assert m["valid"], m["reasons"]
    sf = PlannerParams().safety
    assert m["min_separation_m"] >= sf.d_safe_m + sf.separation_margin_m - 1e-6
    from planner.baselines import START_DELAY_STEP_S

    waited = [np.allclose(v.trajectory.position(START_DELAY_STEP_S), v.trajectory.position(0.0))
              for v in back.vehicles]
    assert not waited[0] and any(waited[1:])  # a later piece waited at its start point
    pitches = {round(math.degrees(c.gimbal_pitch_rad)) for v in back.vehicles
               for c in v.captures}
    assert pitches == {-90, -45}
    # the camera faces N, E, S, W when tilted; photos at the survey's GSD altitude, lines near
    # the tall parts raised to clear them
    yaws = {round(math.degrees(c.yaw_rad)) % 360 for v in back.vehicles for c in v.captures
            if c.gimbal_pitch_rad > -1.5}
    assert yaws == {0, 90, 180, 270}
    z = {round(float(c.pos_enu[2]), 3) for v in back.vehicles for c in v.captures}
    assert min(z) == round(back.metrics["survey_altitude_m"], 3)
    assert max(z) == round(back.metrics["survey_altitude_max_m"], 3)


def test_tsp_baseline_stops_at_each_view_and_splits_the_tour(tmp_path, capsys):
    # reconfleet baseline tsp: greedy views until the coverage target, one tour cut into one
    # piece per vehicle, flown stopping at every view; recomputed metrics agree with the plan's
    params = PlannerParams()
    out = tmp_path / "t.json"
    assert main(["baseline", "tsp", "demo", "-o", str(out), "--uavs", "3"]) == 0
    assert "tsp baseline, 3 vehicles" in capsys.readouterr().out
    back = read_plan(out)
    assert len(back.vehicles) == 3
    assert all(v.captures for v in back.vehicles)
    m = evaluate_plan(back)
    # valid: the smooth curve of a roadmap leg once cut a corner to 2.93 m from the mesh
    assert m["valid"], m["reasons"]
    assert m["coverage"] >= params.recon.target_fraction
    assert m["n_views"] == sum(len(v.captures) for v in back.vehicles)
    for v in back.vehicles:
        tr = v.trajectory
        for c in v.captures:
            assert np.linalg.norm(tr.derivative(c.t_s, 1)) < 1e-6  # at rest at the view
            assert np.allclose(tr.position(c.t_s), c.pos_enu, atol=1e-6)
        start, end = tr.position(0.0), tr.position(tr.duration_s)
        assert np.allclose(start, end, atol=1e-6)  # back to its start point
        assert np.allclose(start[:2], v.launch_enu[:2], atol=1e-6)
    # the views were divided, not repeated: no view is in two vehicles' pieces
    views = [(*np.round(c.pos_enu, 3).tolist(), round(c.yaw_rad, 3))
             for v in back.vehicles for c in v.captures]
    assert len(set(views)) == len(views)


def test_more_vehicles_than_tasks_still_gives_a_valid_plan():
    # nine vehicles, one round on the small demo: some get no task and just hover at the start
    plan = plan_mission(demo_scene(), small_params(max_rounds=1), 9, None, 0, None,
                        vehicle_ids=[f"v{i}" for i in range(9)])
    assert [v.id for v in plan.vehicles] == [f"v{i}" for i in range(9)]
    assert plan.metrics["valid"], plan.metrics["reasons"]
    assert plan.metrics["min_separation_m"] >= plan.planner_params().safety.d_safe_m


def test_planned_separation_includes_the_monitor_margin():
    from planner.params import SafetyParams

    sf = SafetyParams()
    assert sf.planned_separation_m >= sf.d_safe_m + sf.separation_margin_m
    # never below the monitor's pause threshold, whichever margin is larger
    big = SafetyParams(separation_margin_m=4.0, plan_separation_margin_m=1.0)
    assert big.planned_separation_m == pytest.approx(big.d_safe_m + 4.0)
    assert SafetyParams(plan_separation_margin_m=0.0, separation_margin_m=0.0
                        ).planned_separation_m == pytest.approx(sf.d_safe_m)
