"""Missions longer than a battery (issue 14, part 1): the planner's split into sorties, the plan
file's ``sorties`` and the gate over every sortie.

A tiny two-vehicle mission that needs 1.45 Wh per vehicle is split for a battery with 1.28 Wh
usable: every sortie's model energy (recomputed here, climb and landing included) fits, every
sortie starts and ends at rest at the start point above the launch point, the vehicles keep
d_safe in every sortie, the sorties together fly every capture of the mission; the file round
trip keeps them, a file without sorties reads as one sortie, a broken ``sorties`` field is named;
the gate refuses the unsplit plan for that battery (energy above the battery) and accepts the
split one, and a sortie edited to pass beside the other vehicle is refused naming the sortie.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from sortie_helpers import BATTERY, looped_plan, open_sky_context, sortie_params, split_looped

from planner.energy import EnergyParams, trajectory_energy_wh
from planner.errors import PlanFileError, PlanningError
from planner.io import read_plan, write_plan
from planner.mission import check_flyable, ground_wh, min_separation, split_plan
from planner.params import BatteryParams
from planner.yardstick import check_plan


@pytest.fixture(scope="module")
def split() -> tuple:
    return split_looped()


def test_each_sortie_fits_the_battery_and_starts_and_ends_at_rest_at_launch(split) -> None:
    plan, out = split
    params = sortie_params()
    assert out.sorties is not None and len(out.sorties) == 2
    ep = EnergyParams()
    for s in out.sorties:
        for v in s.vehicles:
            h = float(v.trajectory.position(0.0)[2] - v.launch_enu[2])
            wh = ground_wh(h, BATTERY, ep) + trajectory_energy_wh(v.trajectory, ep)
            assert wh <= BATTERY.usable_wh + 1e-9
            assert wh == pytest.approx(s.energy_wh[v.id])
            start = plan.vehicle(v.id).trajectory.position(0.0)
            for t in (0.0, v.trajectory.duration_s):
                st = v.trajectory.state_at(t)
                assert np.linalg.norm(st.pos_enu - start) < 1e-6
                assert np.linalg.norm(st.vel_enu) < 1e-6 and np.linalg.norm(st.acc_enu) < 1e-6
    unsplit = max(ground_wh(float(v.trajectory.position(0.0)[2]), BATTERY, ep)
                  + trajectory_energy_wh(v.trajectory, ep) for v in plan.vehicles)
    assert unsplit > BATTERY.usable_wh  # the mission really needs two batteries
    for sp in out.sortie_plans():
        assert check_plan(sp, params, None, 0.0) == []  # rest, limits, captures, columns
        d, _ = min_separation(sp.vehicles[0].trajectory, sp.vehicles[1].trajectory)
        assert d >= params.safety.d_safe_m
    # the sorties continue each other: sortie 2 joins the mission where sortie 1 left it
    s1, s2 = out.sorties
    assert s1.plan_span_s[1] == s2.plan_span_s[0] and s2.plan_span_s[1] == pytest.approx(
        plan.max_time_s)
    for vp in plan.vehicles:  # every capture of the mission, at its place, in one sortie
        caps = [c for s in out.sorties for c in next(v for v in s.vehicles
                                                     if v.id == vp.id).captures]
        assert len(caps) == len(vp.captures)
        assert np.allclose([c.pos_enu for c in caps], [c.pos_enu for c in vp.captures])
    assert out.metrics["sorties"]["n"] == 2
    assert out.metrics["sorties"]["total_time_s"] > sum(s.duration_s for s in out.sorties) \
        + BATTERY.swap_s


def test_no_battery_keeps_the_plan_and_a_big_one_one_sortie() -> None:
    plan = looped_plan()
    off = sortie_params(BatteryParams())
    assert split_plan(plan, off, open_sky_context(off)) is plan and plan.sorties is None
    big = sortie_params(BatteryParams(capacity_wh=10.0))
    one = split_plan(plan, big, open_sky_context(big))
    assert one.sorties is None and one.metrics["sorties"]["n"] == 1


def test_too_small_a_battery_is_a_planning_error() -> None:
    tiny = sortie_params(BatteryParams(capacity_wh=0.6, cut_step_s=2.0))
    with pytest.raises(PlanningError, match="usable battery"):
        split_plan(looped_plan(), tiny, open_sky_context(tiny))


def test_plan_file_round_trip_and_old_files(split, tmp_path: Path) -> None:
    plan, out = split
    p = write_plan(out, tmp_path / "split.json")
    back = read_plan(p)
    assert back.sorties is not None and len(back.sorties) == 2
    for a, b in zip(out.sorties, back.sorties, strict=True):
        assert a.plan_span_s == b.plan_span_s and a.energy_wh == pytest.approx(b.energy_wh)
        for va, vb in zip(a.vehicles, b.vehicles, strict=True):
            assert np.allclose(va.trajectory.coeffs, vb.trajectory.coeffs)
            assert np.allclose(va.launch_enu, vb.launch_enu)
            assert len(va.captures) == len(vb.captures)
    assert write_plan(back, tmp_path / "again.json").read_bytes() == p.read_bytes()
    old = read_plan(write_plan(plan, tmp_path / "old.json"))  # no "sorties" key at all
    assert "sorties" not in json.loads((tmp_path / "old.json").read_text())
    assert old.sorties is None and old.sortie_plans() == [old]
    d = json.loads(p.read_text())
    d["sorties"][1]["vehicles"][0]["id"] = "uav9"
    (tmp_path / "bad.json").write_text(json.dumps(d))
    with pytest.raises(PlanFileError, match=r"sorties\[1\]\.vehicles\[0\]\.id"):
        read_plan(tmp_path / "bad.json")
    d = json.loads(p.read_text())
    d["sorties"][0]["vehicles"][0]["trajectory"]["segments"][1]["x"][0] += 1.0
    (tmp_path / "jump.json").write_text(json.dumps(d))
    with pytest.raises(PlanFileError, match=r"sorties\[0\]\.vehicles\[0\]\.trajectory"):
        read_plan(tmp_path / "jump.json")


def test_gate_checks_every_sortie_and_the_energy(split) -> None:
    plan, out = split
    params = sortie_params()
    unsplit = check_flyable(plan, params.safety, params.limits, battery=BATTERY)
    assert any("more than the usable battery" in r for r in unsplit.reasons)
    ok = check_flyable(out, params.safety, params.limits, battery=BATTERY)
    assert ok.ok, ok.reasons
    assert any("each of 2 sorties" in c for c in ok.checked)
    # sortie 2's uav2 shifted onto uav1's path: refused, naming the sortie
    v2 = out.sorties[1].vehicles[1]
    shifted = v2.trajectory.coeffs.copy()
    shifted[:, 0, 0] -= 19.0
    from planner.traj import PiecewiseQuintic

    v2.trajectory = PiecewiseQuintic(v2.trajectory.t0_s, v2.trajectory.T_s, shifted)
    v2.captures = []
    try:
        bad = check_flyable(out, params.safety, params.limits, battery=BATTERY)
    finally:
        shifted[:, 0, 0] += 19.0
        v2.trajectory = PiecewiseQuintic(v2.trajectory.t0_s, v2.trajectory.T_s, shifted)
    assert any(r.startswith("sortie 2 of 2:") for r in bad.reasons), bad.reasons
