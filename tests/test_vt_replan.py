"""Re-planning when a vehicle drops out (issue 14, part 2), in virtual time (tests/vt_helpers.py):
the re-planner runs inline (fleet.mission.planning_worker.InlinePlanningExecutor), its result
arriving ``LATENCY_S`` of virtual time after the request, so its splice deadline is met or
missed by the scenario, not by the machine's load.

The short 3-vehicle box plan of tests/replan_helpers.py. uav2 loses its link for good early:
after ``dropout_link_timeout_s`` it leaves the mission, uav1 and uav3 are re-planned
(``replan_splice_lead_s`` ahead) and finish its work: coverage >= 90 % of the full fleet's, no
pair of the three (the dropped one included, simulator truth) closer than d_safe, and the splice
has no jump: the commanded trajectories are C2-continuous there, and in telemetry the vehicles
stay on them with the velocity changing within the acceleration limit and the acceleration
within the jerk a minimum-jerk plan can have. Then: ``drop`` (cmd/drop) with a re-plan stopped by
its work budget and its refinement (the second re-plan); a low battery: that vehicle returns
alone and the others are re-planned around its return columns; a re-plan slower than its splice
lead: re-made from the fleet paused (the deadline read on the mission's injected clock).
The same over real MAVSDK/UDP with the real planning process: tests/test_fly_dropout.py.
"""

from __future__ import annotations

import asyncio
import dataclasses
import itertools
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import tolerances
from replan_helpers import (
    REPLAN,
    box_plan,
    box_prep,
    coverage_taken,
    full_coverage,
    min_pair_distance_m,
    scene,
)
from vt_helpers import VtFlight

from fleet.mission import FlightEvent, InlinePlanningExecutor, LocalReplanner
from fleet.stream import ClockState, Setpoint, TrackingCorrection, VirtualTime, run_virtual
from planner.frames import VehicleFrame
from planner.params import BatteryParams

#: a hang guard, not a bound: these flights are CPU only (virtual time, the re-planner inline,
#: 7-15 s of CPU each); in a 5-worker suite at load ~20 one took 300 s (the default guard) while
#: 2 s of its 112 s of virtual time were left
pytestmark = pytest.mark.timeout(900)

IDS = ("uav1", "uav2", "uav3")
T_LINK_DROP_S = 3.0  # mission time
#: virtual seconds a re-plan takes (inline): well within the 4 s splice lead
LATENCY_S = 1.0
#: a re-plan stopped by its work budget at once, refined soon after (the box plan is short)
REPLAN_REFINED = REPLAN.model_copy(update={"max_expansions_total": 2,
                                           "refine_max_expansions_total": 60})
#: telemetry windows of the splice checks (s): the velocity and acceleration differences
WINDOW_S = 0.3


class Recorder:
    """Per physics step: every vehicle's true ENU position; per flying vehicle each new
    telemetry sample (virtual time, mission time tau, pos_enu, vel_enu); at ``replan_started``
    the trajectories flown then (the splice's "before")."""

    def __init__(self, f: VtFlight, tele_ids: tuple[str, ...]) -> None:
        self.f = f
        self.true_pos: list[np.ndarray] = []  # (3, 3) per step
        self.tele: dict[str, list[tuple[float, float, np.ndarray, np.ndarray]]] = {
            v: [] for v in tele_ids}
        self.before: dict[str, Any] = {}
        # simulator truth: each vehicle's true local NED about its simulated home, to plan ENU
        self._frames = [VehicleFrame(f.plan.origin, f.vehicle(v).spec.home) for v in IDS]
        f.sim.on_step.append(self._step)
        f.m.on_event.append(self._event)

    def _step(self) -> None:
        m = self.f.m
        self.true_pos.append(np.array([fr.ned_to_plan_enu(self.f.vehicle(v).true_pos_ned())
                                       for v, fr in zip(IDS, self._frames, strict=True)]))
        if not m.clock.started:
            return
        tau = m.clock.state().tau_s
        for vid, out in self.tele.items():
            pv = m.vehicles[vid].pos_vel_enu()
            if pv is not None and (not out or not np.array_equal(out[-1][2], pv[0])):
                out.append((self.f.vt.now(), tau, pv[0].copy(), pv[1].copy()))

    def _event(self, e: FlightEvent) -> None:
        if e.kind == "replan_started" and not self.before:
            self.before = {v: self.f.m.generators[v].trajectory for v in e.data["vehicles"]}


def _flight(plan: Any, rp: Any = REPLAN, latency_s: float = LATENCY_S,
            **tol: Any) -> tuple[VtFlight, LocalReplanner, Recorder]:
    f = VtFlight(plan, tolerances(**tol))
    ex = InlinePlanningExecutor(latency_s)
    f.m.replanner = rep = LocalReplanner(plan, rp, scene=scene(), executor=ex)
    return f, rep, Recorder(f, ("uav1", "uav3"))


def _fly_dropping_uav2(f: VtFlight, rep: Any, until: str) -> Any:
    """Fly ``f``: uav2 dropped by the operator (cmd/drop) at ``T_LINK_DROP_S`` of execution,
    the scenario ends at the event ``until``; the re-planner ``rep`` closed after."""

    async def scenario(f: VtFlight, task: object) -> None:
        await rep.warm()
        await f.executing(T_LINK_DROP_S)
        f.m.drop("uav2")
        await f.event(until)

    try:
        return f.fly(scenario)
    finally:
        rep.close()


def _assert_no_jump(f: VtFlight, rec: Recorder, t_splice_s: float) -> None:
    """The splice is continuous: commanded (the trajectory before and after, position, velocity
    and acceleration at ``t_splice_s``) and flown (telemetry around it: on the trajectory, the
    velocity changing within the acceleration limit, the acceleration within a jerk bound)."""
    lim = box_prep().params.limits
    a_max = 1.5 * lim.a_max_mps2 + 1.0  # as the real-time test: tracking error on top
    j_max = 4.0 * a_max / WINDOW_S  # no step of the acceleration (a step: ~a / one sample)
    for vid, rows in rec.tele.items():
        old, new = rec.before[vid], f.m.generators[vid].trajectory
        assert new is not old, vid
        eps = 1e-6
        for k in range(3):  # C2 at the splice
            a = old.position(t_splice_s) if k == 0 else old.derivative(t_splice_s, k)
            b = new.position(t_splice_s + eps) if k == 0 else new.derivative(t_splice_s + eps, k)
            assert float(np.linalg.norm(np.asarray(a) - np.asarray(b))) < 1e-3, (vid, k, a, b)
        near = [r for r in rows if t_splice_s - 1.5 <= r[1] <= t_splice_s + 2.5]
        assert len(near) > 20, (vid, len(near))
        t = np.array([r[0] for r in near])
        acc: list[tuple[float, np.ndarray]] = []
        for t0, _, _, v0 in near:
            j = int(np.searchsorted(t, t0 + WINDOW_S))
            if j < len(near):
                t1, v1 = near[j][0], near[j][3]
                a01 = (v1 - v0) / (t1 - t0)
                assert float(np.linalg.norm(a01)) <= a_max, (vid, t0, v0, v1)
                acc.append((t0, a01))
        ta = np.array([x[0] for x in acc])
        for t0, a0 in acc:
            j = int(np.searchsorted(ta, t0 + WINDOW_S))
            if j < len(acc):
                jerk = float(np.linalg.norm(acc[j][1] - a0)) / (acc[j][0] - t0)
                assert jerk <= j_max, (vid, t0, jerk)
        err = max(float(np.linalg.norm(p - new.position(tau))) for _, tau, p, _ in near)
        assert err < 1.0, (vid, err)


def _assert_finished_by_the_two(f: VtFlight, rec: Recorder, res: Any,
                                lost: bool = True) -> FlightEvent:
    """uav1 and uav3 re-planned, flew on, landed, coverage and separation; ``lost``: uav2
    lost its link (still holding in the air at the end, reported not landed)."""
    m = f.m
    kinds = f.kinds()
    assert "replanned" in kinds, [f"{e.kind}: {e.message}" for e in m.events]
    ev = next(e for e in m.events if e.kind == "replanned")
    assert ev.data["vehicles"] == ["uav1", "uav3"] and ev.data["splice_in_s"] > 0
    assert "paused" not in kinds  # the others flew on
    assert res.phase == "landed" and res.landed["uav1"] and res.landed["uav3"], res
    on_ground = f.on_ground()
    assert on_ground["uav1"] and on_ground["uav3"]
    if lost:  # still holding where it lost its link: reported, not landed
        assert not res.landed["uav2"] and not on_ground["uav2"]
    full = full_coverage(f.plan)
    flown = coverage_taken(m.captures.manifest)
    assert flown >= 0.9 * full, (flown, full, ev.data)
    d_min = min_pair_distance_m(rec.true_pos)  # the dropped vehicle included
    assert d_min >= m.safety.d_safe_m, d_min
    return ev


#: the tracking correction as deployed (deploy/px4-sitl.yaml), on in the link-loss re-plan
CORRECTION = {"tracking_correction": True, "tracking_correction_gain_per_s": 0.6,
              "tracking_correction_p": 0.4, "tracking_correction_max_m": 0.8}
#: per plan setpoint: mission time tau, the correction in it, (its object, its resets)
CorrRows = list[tuple[float, np.ndarray, tuple[TrackingCorrection, int]]]
#: the largest change of the correction from one setpoint to the next near the splice (m): a
#: few monitor updates' worth (integral and proportional part), far below the bound
CORRECTION_STEP_M = 0.1


def _spy_corrections(f: VtFlight, vids: tuple[str, ...]
                     ) -> dict[str, CorrRows]:
    """Per vehicle, every plan setpoint's row (``CorrRows``)."""
    out: dict[str, CorrRows] = {v: [] for v in vids}
    for vid in vids:
        gen = f.m.generators[vid]
        real = gen.at

        def spy(state: ClockState, gen: Any = gen, real: Any = real,
                rows: CorrRows = out[vid]) -> Setpoint:
            sp = real(state)
            c = gen.correction
            if c is not None:
                rows.append((state.tau_s, c.offset_enu, (c, c.resets)))
            return sp
        gen.at = spy  # type: ignore[method-assign]
    return out


def _assert_correction_kept(rows: CorrRows, t_from_s: float, t_splice_s: float,
                            max_m: float) -> None:
    """From the re-plan's swap (mission time ``t_from_s``) across its splice the correction
    goes on (the same, not reset, no step), always within its bound."""
    assert max(float(np.linalg.norm(o)) for _, o, _ in rows) <= max_m + 1e-9
    near = [(o, c) for tau, o, c in rows if t_from_s - 1.0 <= tau <= t_splice_s + 1.0]
    assert len(near) > 20, len(near)
    assert near[0][1][0] is near[-1][1][0] and near[0][1][1] == near[-1][1][1]  # not reset
    assert float(np.linalg.norm(near[0][0])) > 0.0  # there was a correction to keep
    steps = [float(np.linalg.norm(b[0] - a[0])) for a, b in itertools.pairwise(near)]
    assert max(steps) <= CORRECTION_STEP_M, max(steps)


def test_one_of_three_loses_its_link_for_good_and_the_other_two_finish_its_work() -> None:
    """With the tracking correction on (as deployed): kept across the splice, no step in it,
    within its bound."""
    f, rep, rec = _flight(box_plan(), dropout_link_timeout_s=2.0, replan_splice_lead_s=4.0,
                          **CORRECTION)
    corr: dict[str, CorrRows] = {}

    async def scenario(f: VtFlight, task: object) -> None:
        await rep.warm()  # the scene prepared at flight start (LATENCY_S of virtual time)
        corr.update(_spy_corrections(f, ("uav1", "uav3")))
        await f.executing(T_LINK_DROP_S)
        f.vehicle("uav2").link_drop(100_000.0)  # for good
        await f.event("replanned")

    try:
        res = f.fly(scenario)
    finally:
        rep.close()
    ev = _assert_finished_by_the_two(f, rec, res)
    drop = next(e for e in f.m.events if e.kind == "dropout")
    assert drop.vehicle_id == "uav2" and "link lost" in drop.data["reason"]
    # the re-plan's result came LATENCY_S after its request, on the mission's clock
    assert ev.data["drop_to_applied_s"] == pytest.approx(LATENCY_S, abs=0.05)
    _assert_no_jump(f, rec, ev.data["t_splice_s"])
    for rows in corr.values():
        _assert_correction_kept(rows, ev.data["t_splice_s"] - ev.data["splice_in_s"],
                                ev.data["t_splice_s"], CORRECTION["tracking_correction_max_m"])


def test_drop_command_then_the_refinement_of_a_replan_stopped_by_its_budget() -> None:
    """``drop`` (cmd/drop) of uav2: the first re-plan stops on its tiny work budget, the second
    (``replan_refine_lead_s`` ahead, ``refine_max_expansions_total``) is spliced in while the
    two fly on; both splices continuous, the refinement covers at least what the first did."""
    f, rep, rec = _flight(box_plan(), REPLAN_REFINED, replan_splice_lead_s=4.0,
                          replan_refine_lead_s=8.0)
    m = f.m
    res = _fly_dropping_uav2(f, rep, until="replan_refined")
    drop = next(e for e in m.events if e.kind == "dropout")
    assert drop.vehicle_id == "uav2" and drop.data["reason"] == "operator"
    ev = _assert_finished_by_the_two(f, rec, res, lost=False)
    assert res.landed["uav2"]  # linked: held, then landed with the fleet
    assert ev.data["stop_reason"].startswith("re-plan work budget"), ev.data
    ref = next(e for e in m.events if e.kind == "replan_refined")
    started = next(e for e in m.events if e.kind == "replan_refine_started")
    assert ref.data["vehicles"] == ["uav1", "uav3"] and ref.data["splice_in_s"] > 0
    assert ref.data["t_splice_s"] == pytest.approx(started.data["t_splice_s"])
    tau_applied = ev.data["t_splice_s"] - ev.data["splice_in_s"]  # the first applied then
    assert ref.data["t_splice_s"] == pytest.approx(tau_applied + 8.0, abs=0.1)
    assert ref.data["t_splice_s"] > ev.data["t_splice_s"]
    assert ref.data["coverage_reachable"] >= ev.data["coverage_reachable"] - 1e-9, (ref, ev)
    assert [r["t_splice_s"] for r in m.snapshot()["dropout"]["replans"]] == [
        ev.data["t_splice_s"], ref.data["t_splice_s"]]
    assert rep.executor.calls == 3  # prepare, re-plan, refinement: all inline
    # the first splice: C2 against the plan; the flown trajectory is the refined one after its
    # own splice, equal to the first re-plan before it
    _assert_no_jump_commanded(rec.before, m.generators, ev.data["t_splice_s"])


def _assert_no_jump_commanded(before: dict[str, Any], gens: Any, t_s: float) -> None:
    for vid, old in before.items():
        new = gens[vid].trajectory
        for k in range(3):
            a = old.position(t_s) if k == 0 else old.derivative(t_s, k)
            b = new.position(t_s + 1e-6) if k == 0 else new.derivative(t_s + 1e-6, k)
            assert float(np.linalg.norm(np.asarray(a) - np.asarray(b))) < 1e-3, (vid, k)


def test_low_battery_vehicle_returns_alone_and_the_others_take_its_tasks() -> None:
    """uav2 (the box plan planned with a battery) reports a battery far below the energy model
    early: it flies its own planned return (Hold, climb above the others' plans, level, descend
    over its launch point) and lands there; uav1 and uav3 fly on (no fleet-wide return) and,
    while it flies home, are re-planned around its return columns; all three land, never
    closer than d_safe (simulator truth)."""
    plan = box_plan()
    plan = dataclasses.replace(plan, params={**plan.params, "battery": BatteryParams(
        capacity_wh=20.0, live_margin_pct=10.0).model_dump()})
    f, rep, rec = _flight(plan, replan_splice_lead_s=4.0)
    m = f.m

    async def scenario(f: VtFlight, task: object) -> None:
        await rep.warm()
        await f.executing(1.0)
        f.vehicle("uav2").low_battery(60.0)  # far below the model's ~98 %
        await f.event("replanned")

    try:
        res = f.fly(scenario)
    finally:
        rep.close()
    msgs = [f"{e.kind}: {e.message}" for e in m.events]
    ev = {e.kind: e for e in reversed(m.events)}
    assert ev["battery_below_plan"].vehicle_id == "uav2" and ev["battery_below_plan"].data[
        "alone"], msgs
    assert ev["battery_return"].vehicle_id == "uav2" and ev["battery_return"].data["separated"]
    assert "replanned" in ev, msgs
    assert ev["replanned"].data["vehicles"] == ["uav1", "uav3"]
    assert ev["battery_return"].t_s < ev["replanned"].t_s  # re-planned while it flew home
    assert ev["battery_return_landed"].data["launch_offset_m"] < 1.5
    assert f.landed_from_launch_m("uav2") < 1.5
    phases = [e.data.get("phase") for e in m.events if e.kind == "phase"]
    assert "returning" not in phases and "paused" not in phases, phases
    assert res.phase == "landed" and all(res.landed.values()), res
    assert all(f.on_ground().values())
    assert min_pair_distance_m(rec.true_pos) >= m.safety.d_safe_m
    _assert_no_jump_commanded(rec.before, m.generators, ev["replanned"].data["t_splice_s"])


def test_a_replan_slower_than_its_splice_lead_is_made_again_from_the_fleet_paused() -> None:
    """The re-plan takes 6 s (virtual) against a 4 s splice lead: on the mission's clock it
    arrives after its splice time, so it is not applied; the fleet pauses, is re-planned from
    where it stopped (a splice that cannot be missed), resumes on it and finishes."""
    f, rep, rec = _flight(box_plan(), latency_s=6.0, replan_splice_lead_s=4.0)
    m = f.m
    res = _fly_dropping_uav2(f, rep, until="replanned")
    kinds = f.kinds()
    retry = next(e for e in m.events if e.kind == "replan_retry")
    assert "missed its splice time" in retry.message and "took 6.0 s" in retry.message
    starts = [e for e in m.events if e.kind == "replan_started"]
    assert [e.data["attempt"] for e in starts] == [1, 2]
    ev = next(e for e in m.events if e.kind == "replanned")
    assert ev.data["t_splice_s"] == pytest.approx(starts[1].data["t_splice_s"])
    assert kinds.index("replan_retry") < kinds.index("paused") < kinds.index("replanned") \
        < kinds.index("resumed")
    assert res.phase == "landed" and res.landed["uav1"] and res.landed["uav3"], res
    assert min_pair_distance_m(rec.true_pos) >= m.safety.d_safe_m
    _assert_no_jump_commanded(rec.before, m.generators, ev.data["t_splice_s"])


def test_the_inline_executor_yields_after_its_latency_on_the_loop_clock_and_raises_there() -> None:
    vt = VirtualTime()

    async def main() -> None:
        loop = asyncio.get_running_loop()
        ex = InlinePlanningExecutor(2.5)
        t0 = loop.time()
        assert await ex.run(pow, 2, 3) == 8
        assert loop.time() - t0 == pytest.approx(2.5)  # virtual seconds
        with pytest.raises(ZeroDivisionError):
            await ex.run(divmod, 1, 0)
        assert ex.calls == 2
        ex.close()
        with pytest.raises(RuntimeError, match="closed"):
            ex.run(pow, 2, 3)

    run_virtual(main(), vt)
    with pytest.raises(ValueError, match="latency_s"):
        InlinePlanningExecutor(-1.0)
