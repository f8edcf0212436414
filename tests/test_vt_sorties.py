"""Sorties in virtual time (issue 14, part 1; tests/vt_helpers.py). A two-vehicle mission split
for a small battery (tests/sortie_helpers.py) flies sortie 1, lands every vehicle and waits in
SWAP; a resume with a battery below the next sortie's need is refused by the preflight (the
mission stays in SWAP), a resume after the swap flies sortie 2; the capture manifest numbers
both sorties' captures in one sequence on one mission clock, and the report's sortie rows show
it (daemon.reports.sortie_rows). A vehicle whose live battery falls more than the margin below
the model returns alone, early, on a planned path while the other flies on
(fleet.mission.battery_return). A vehicle dropped during a sortie has its work re-split onto
the others' later sorties in SWAP (fleet.mission.sortie_dropout)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import tolerances
from sortie_helpers import open_sky_context, split_looped, split_wide
from vt_helpers import VtFlight

from daemon.reports.sortie_rows import sortie_rows
from fleet.mission import InlinePlanningExecutor, LocalReplanner, MissionRecorder
from fleet.mission import enabled as dropout_enabled
from planner.io import read_plan
from planner.params import BatteryParams


def test_two_sorties_with_swap_and_resume(tmp_path: Path) -> None:
    _, plan = split_looped()
    assert plan.sorties is not None and len(plan.sorties) == 2
    n_caps = sum(len(v.captures) for s in plan.sorties for v in s.vehicles)
    f = VtFlight(plan)
    m = f.m
    m.recorder = rec = MissionRecorder.create(tmp_path, "sorties")  # its events: the report

    async def scenario(f: VtFlight, task: object) -> None:
        await f.until(lambda: m.phase == "swap", "SWAP after sortie 1")
        assert not any(v.true_state().armed for v in f.sim.vehicles)
        assert len(m.sorties.figures) == 1
        # not swapped: uav1's battery is below what sortie 2 needs -> stays in SWAP
        f.vehicle("uav1").low_battery(40.0)
        await f.until(lambda: m.vehicles["uav1"].battery_pct < 50.0, "the low battery seen")
        n_fail = f.kinds().count("preflight_failed")
        m.resume()
        await f.until(lambda: f.kinds().count("preflight_failed") > n_fail, "refused")
        await f.until(lambda: m.phase == "swap", "back in SWAP")
        ev = [e for e in m.events if e.kind == "preflight_failed"][-1]
        assert "uav1" in ev.message and "needs more battery" in ev.message
        f.vehicle("uav1").low_battery(100.0)  # the swap
        await f.until(lambda: m.vehicles["uav1"].battery_pct > 90.0, "the fresh battery seen")
        m.resume()

    res = f.fly(scenario)
    assert res.phase == "landed" and all(res.landed.values()), res
    assert res.success and res.captures_taken == res.captures_planned == n_caps
    assert [s["sortie"] for s in res.sorties] == [1, 2] and res.sorties_planned == 2
    assert [s["captures_taken"] for s in res.sorties] == [
        sum(len(v.captures) for v in s.vehicles) for s in plan.sorties]
    rows = m.captures.manifest
    assert [r["index"] for r in rows] == list(range(n_caps))
    d1 = res.sorties[0]["duration_s"]
    late = [r for r in rows if r["mission_time_s"] > d1]  # sortie 2's, on the same clock
    assert len(late) == res.sorties[1]["captures_taken"]
    assert all(abs(r["mission_time_s"] - r["planned_time_s"]) <= 1.0 / m.tol.setpoint_rate_hz
               for r in rows)
    kinds = f.kinds()
    assert kinds.count("swap") == 1 and kinds.count("takeoff") == 2
    assert all(f.on_ground().values())
    # the report's sortie rows, from the recorded events; sorties.json written in SWAP
    assert json.loads((rec.dir / "sorties.json").read_text())["next_sortie"] == 2
    rows = sortie_rows([json.loads(line) for line in
                        (rec.dir / "events.jsonl").read_text().splitlines()])
    assert [r[0] for r in rows[1:]] == ["1", "2"] and rows[1][1] == "uav1, uav2"
    f1, f2 = res.sorties
    assert float(rows[1][3]) == pytest.approx(f1["mission_clock_end_s"], abs=0.05)
    assert float(rows[2][2]) == pytest.approx(float(rows[1][3]), abs=0.05)  # one clock
    assert rows[1][4] == f"{f1['captures_taken']} / {f1['captures_planned']}"
    assert float(rows[1][6]) >= 0.0 and rows[2][6] == "-"  # the swap, then none
    assert "uav1 " in rows[1][5] and "(" in rows[1][5]  # used (planned) per vehicle
    assert f1["battery_planned_pct"]["uav1"] > 0 and f2["battery_pct_start"]["uav1"] > 90.0
    rec.close()


def test_battery_below_the_model_returns_that_vehicle_alone() -> None:
    """uav2's battery falls far below the model: uav2 alone flies its planned return (climb,
    level above the other's plan, descend over its launch point) and lands there while uav1
    flies its whole plan; no re-planner here, so an event says its tasks are not re-planned."""
    plan, _ = split_looped()  # one flight, planned for a 10 Wh battery (fits)
    params = dict(plan.params)
    params["battery"] = BatteryParams(capacity_wh=10.0, live_margin_pct=10.0).model_dump()
    plan.params = params
    f = VtFlight(plan)
    m = f.m

    def homing() -> bool:  # the status says so while it flies home
        d = m.snapshot().get("dropout") or {}
        return (d.get("battery_returns") or {}).get("uav2", {}).get("state") == "returning" \
            and d["dropped"]["uav2"]["reason"] == "battery below plan"

    async def scenario(f: VtFlight, task: object) -> None:
        await f.executing(3.0)
        f.vehicle("uav2").low_battery(60.0)  # far below the model's ~95 %
        await f.until(homing, "uav2 on its own way home")

    res = f.fly(scenario)
    ev = {e.kind: e for e in reversed(m.events)}
    below = ev["battery_below_plan"]
    assert below.vehicle_id == "uav2" and below.data["planned_pct"] > 85.0 and below.data["alone"]
    home = ev["battery_return"]
    assert home.vehicle_id == "uav2" and home.data["separated"] and home.data["captures_left"] > 0
    assert ev["battery_return_landed"].data["launch_offset_m"] < 1.5
    assert f.landed_from_launch_m("uav2") < 1.5
    assert "no re-planner" in ev["battery_return_no_replan"].data["reason"]
    # the others kept flying: no fleet-wide return, no pause; uav1 took all its captures
    phases = [e.data.get("phase") for e in m.events if e.kind == "phase"]
    assert "returning" not in phases and "paused" not in phases, phases
    assert m.captures.done("uav1") == len(plan.vehicle("uav1").captures)
    assert m.captures.done("uav2") < len(plan.vehicle("uav2").captures)
    assert res.phase == "landed" and all(res.landed.values()) and all(f.on_ground().values())
    assert not res.success and res.captures_planned == sum(len(v.captures)
                                                           for v in plan.vehicles)
    assert ev["battery_return_landed"].t_s < ev["plan_complete"].t_s  # uav1 still flew
    assert m.monitor.min_separation_m >= m.safety.d_safe_m


@pytest.mark.timeout(900)  # three sorties in virtual time: about 20-30 s of CPU
def test_a_vehicle_dropped_in_a_sortie_has_its_work_resplit_in_swap(tmp_path: Path) -> None:
    """Three vehicles, two sorties: uav2 is dropped (``drop``, as ``cmd/drop``) during sortie 1.
    uav1 and uav3 fly their own legs of sortie 1 on (no pause); in SWAP its captures from the
    drop on are re-split onto their later sorties (planner.mission.sortie_replan, inline with
    the mission's sortie context), an event and the status give the cost, the re-split plan is
    written; every following sortie flies without arming uav2, and the others take every
    re-allocated capture, never closer than d_safe (nor to uav2's column: the pieces of its
    path near it are reported unreachable)."""
    plan, params = split_wide()
    f = VtFlight(plan, tolerances(dropout_link_timeout_s=2.0))
    m = f.m
    m.sortie_context = open_sky_context(params)
    m.recorder = rec = MissionRecorder.create(tmp_path, "sortie-drop")
    seen: dict[str, object] = {"uav2_armed": [], "swaps": 0}
    rest = ("uav1", "uav3")

    async def scenario(f: VtFlight, task: object) -> None:
        await f.executing(2.0)
        assert dropout_enabled(m)
        m.drop("uav2")
        await f.until(lambda: m.phase == "swap", "SWAP after sortie 1")
        seen["status"] = m.snapshot().get("dropout")
        while m.phase == "swap":
            seen["swaps"] += 1  # type: ignore[operator]
            for vid in rest:  # the battery swap
                f.vehicle(vid).low_battery(100.0)
            await f.until(lambda: all(m.vehicles[v].battery_pct >= 99.9 for v in rest),
                          "fresh batteries seen")
            m.resume()
            await f.until(lambda: m.phase in ("executing", "landed", "failed"), "the next one")
            seen["uav2_armed"].append(f.vehicle("uav2").true_state().armed)  # type: ignore
            if not m.sorties.has_next():
                return  # the last one: the flight ends with it
            await f.until(lambda: m.phase in ("swap", "failed"), "the next SWAP")

    res = f.fly(scenario)
    ev = {e.kind: e for e in reversed(m.events)}
    assert "sortie_dropout" in ev and ev["sortie_replanned"].vehicle_id == "uav2"
    phases = [e.data.get("phase") for e in m.events if e.kind == "phase"]
    assert "paused" not in phases and "returning" not in phases, phases
    rp = ev["sortie_replanned"].data
    lost = [c for c in plan.vehicle("uav2").captures if c.t_s >= m.sorties.drop_from_s["uav2"]]
    # uav2 landed where it was dropped, beside its own path: the pieces of its path within
    # d_safe of its column cannot be flown (reported), the others are re-allocated
    assert rp["captures_reallocated"] + rp["captures_unreachable"] == len(lost)
    assert rp["captures_reallocated"] > 0 and rp["captures_unreachable"] > 0
    assert 0.0 < rp["coverage_reachable"] < 1.0 and rp["added_time_s"] > 0.0
    assert seen["status"]["sortie_replans"][0]["dropped"] == "uav2"  # type: ignore[index]
    assert res.phase == "landed" and all(f.on_ground().values()), res
    n = len(m.sorties.plans)
    assert n == rp["sorties"] and seen["swaps"] == n - 1 and res.sorties_planned == n
    assert seen["uav2_armed"] == [False] * (n - 1)  # never armed again
    own = sum(len(v.captures) for s in plan.sorties for v in s.vehicles if v.id in rest)
    assert sum(m.captures.done(v) for v in rest) == own + rp["captures_reallocated"]
    assert m.monitor.min_separation_m >= m.safety.d_safe_m
    back = read_plan(rec.dir / "plan_resplit.json")
    assert len(back.sorties) == n and back.sorties[1].replan["dropped"] == "uav2"
    assert json.loads((rec.dir / "sorties.json").read_text())["replans"][0] == {
        k: v for k, v in rp.items() if k in back.metrics["sortie_replans"][0]}
    rec.close()


def test_a_resplit_that_fails_is_an_event_and_the_mission_waits_in_swap() -> None:
    """The re-split raises what its re-planner raises (here: the plan's scene cannot be
    prepared, a synthetic plan is no reloadable scene; the daemon's worker raises
    PlanningFailed): an event says why, the mission waits in SWAP for the operator (``land``
    ends it there), nothing is flown for uav2 again."""
    plan, _ = split_wide()
    f = VtFlight(plan, tolerances(dropout_link_timeout_s=2.0))
    m = f.m
    ex = InlinePlanningExecutor()
    m.replanner = rep = LocalReplanner(plan, executor=ex)  # no scene: it cannot prepare one

    async def scenario(f: VtFlight, task: object) -> None:
        await f.executing(2.0)
        assert dropout_enabled(m) and m.sorties.has_sorties
        m.drop("uav2")
        await f.until(lambda: m.phase == "swap", "SWAP after sortie 1")
        await m.land()

    res = f.fly(scenario)
    rep.close()
    ev = {e.kind: e for e in reversed(m.events)}
    assert "sortie_dropout" in ev and "sortie_replanned" not in ev
    failed = ev["sortie_replan_failed"]
    assert failed.vehicle_id == "uav2" and "synthetic" in failed.data["reason"]
    assert ex.calls >= 1 and not m.sorties.replans
    assert res.phase == "landed" and all(f.on_ground().values()), res
