"""A vehicle drops out for good and the others are re-planned (issue 14, part 2), on the
simulated fleet over real MAVSDK/UDP on 127.0.0.1 with the real planning worker process
(``LocalReplanner``'s default executor, fleet.mission.planning_worker), on the real clock.

What only this flight shows (the scenarios and their every check run in virtual time, with the
re-planner inline: tests/test_vt_replan.py): the re-plan request and result cross to and from a
spawned planning process and are spliced in while the setpoint stream runs on the real clock,
and the MAVSDK telemetry through the splice shows no jump. So it is kept
short: uav2 of three (the box plan of tests/replan_helpers.py) loses its link for good one second
into the plan; after ``dropout_link_timeout_s`` it leaves the mission, uav1 and uav3 are
re-planned ``replan_splice_lead_s`` ahead; once the telemetry has covered the splice the operator
lands the fleet. Checked: the re-plan was applied in time (no pause; on a machine too busy for
the splice lead, its designed retry from the fleet paused), no jump at the splice (the vehicles'
velocity changes as the setpoints command it, and their telemetry is on the spliced
trajectories; the commanded trajectories are C2 there), no pair of the three (simulator truth)
closer than d_safe, the two land.

The velocity check is judged on the simulator's clock, not the wall clock: MAVSDK's telemetry
samples carry no time, and stamping them when the event loop reads them divides a velocity change
by a wall interval that a busy machine stretches or shrinks (a late read, a simulator thread
catching up). The sampler reads each vehicle's true state (``TrueState.t_s``, its velocity) at
once instead, with the velocity the setpoints command then (the vehicle's SetpointGenerator at
the mission clock's state: the trajectory's velocity times the clock's rate). What is bounded is
the flown change of velocity minus the commanded one: on the retry path the splice lies in the
clock's pause and resume ramps, where the commanded acceleration itself reaches 3.15-3.33 m/s^2
(``traj' * rate_dot`` on top of ``traj''``: measured beside two busy loops), close to the old
bound on the flown acceleration (1.5 a_max + 1 = 4.0) that did not count the ramp, while the
flown-minus-commanded residual stayed at 0.6 m/s^2.
"""

from __future__ import annotations

import asyncio
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import QUICK_SIM, fleet_for, safety, sim_for, tolerances, wait_for
from replan_helpers import REPLAN, box_plan, box_prep, keep_resuming, min_pair_distance_m, scene
from sim_helpers import BUSY_DEADMAN_STALL_S, GUARD_SCALE, free_base_port

from fleet.mission import FleetMission, LocalReplanner
from planner.frames import VehicleFrame, geodetic_to_enu

T_LINK_DROP_S = 1.0  # mission time
SPLICE_LEAD_S = 4.0  # mission time from the re-plan's request to its splice
AFTER_SPLICE_S = 2.5  # telemetry kept this long past the splice (mission time), then land
CHECKED = ("uav1", "uav3")  # the two re-planned vehicles, whose splice is checked
WINDOW_S = 0.3  # simulator seconds over which a change of velocity is taken


@pytest.mark.slow
def test_a_replan_from_the_planning_process_is_spliced_in_without_a_jump() -> None:
    plan = box_plan()
    # the dead-man is not under test here (its Hold of every vehicle is another test's
    # subject): beside two busy loops the loop stalls 0.9-2.2 s (sim_helpers), past the 2 s
    # this test had; a Hold near the splice (the vehicles brake off their setpoints, the clock
    # frozen) is a velocity change no setpoint commanded, which the splice check rejects
    tol = tolerances(dropout_link_timeout_s=1.0, replan_splice_lead_s=SPLICE_LEAD_S,
                     deadman_stall_s=BUSY_DEADMAN_STALL_S)
    base = free_base_port(3)
    with sim_for(plan, base, params=QUICK_SIM) as sim:  # neither takeoff nor landing is tested
        m = FleetMission(plan, fleet_for(3, base), tol, safety())
        rep = LocalReplanner(plan, REPLAN, scene=scene())  # a spawned planning process
        m.replanner = rep
        true_pos: list[np.ndarray] = []  # (3, 3) per sample: every vehicle, simulator truth
        tele: dict[str, list[tuple[float, np.ndarray]]] = {
            v: [] for v in CHECKED}  # (tau, pos_enu) of each new MAVSDK telemetry sample
        # (simulator time t_s, tau, flown vel_enu, commanded vel_enu), simulator truth
        flown: dict[str, list[tuple[float, float, np.ndarray, np.ndarray]]] = {
            v: [] for v in CHECKED}
        frames = {v: VehicleFrame(plan.origin, sim.vehicle(v).spec.home) for v in CHECKED}
        before: dict[str, Any] = {}  # the trajectories flown when the applied re-plan started

        def on_event(e: Any) -> None:
            if e.kind == "replan_started" and replanned() is None:
                before.update({v: m.generators[v].trajectory for v in e.data["vehicles"]})
        m.on_event.append(on_event)

        async def sample() -> None:
            while True:
                truth = {v: sim.vehicle(v).true_state() for v in ("uav1", "uav2", "uav3")}
                true_pos.append(np.array([geodetic_to_enu(np.asarray(st.lla), plan.origin)
                                          for st in truth.values()]))
                cs = m.clock.state()
                for vid in CHECKED:  # the setpoint's velocity: what the generator sends now
                    flown[vid].append((truth[vid].t_s, cs.tau_s,
                                       frames[vid].vector_ned_to_enu(truth[vid].vel_ned),
                                       m.generators[vid].at(cs).vel_enu))
                    pv = m.vehicles[vid].pos_vel_enu()
                    if pv is not None and (not tele[vid] or not np.array_equal(tele[vid][-1][1],
                                                                               pv[0])):
                        tele[vid].append((cs.tau_s, pv[0].copy()))
                await asyncio.sleep(0.02)

        def replanned() -> Any:
            return next((e for e in m.events if e.kind in ("replanned", "replan_failed")), None)

        async def main() -> Any:
            await rep.warm()
            await m.connect()
            await m.preflight()
            task = asyncio.create_task(m.run())
            sampler = asyncio.create_task(sample())
            op = asyncio.create_task(keep_resuming(m))
            try:
                assert await wait_for(m, lambda: m.mission_time_s >= T_LINK_DROP_S
                                      or task.done(), 60.0)
                sim.vehicle("uav2").link_drop(100_000.0)  # for good
                assert await wait_for(m, lambda: replanned() is not None or task.done(), 60.0)
                ev = replanned()
                if ev is not None and ev.kind == "replanned":
                    t_end = ev.data["t_splice_s"] + AFTER_SPLICE_S
                    assert await wait_for(m, lambda: m.mission_time_s >= t_end
                                          or task.done(), 60.0)
                    if not task.done():
                        await m.land()  # the splice is what this flight shows
                return await asyncio.wait_for(task, GUARD_SCALE * 180.0)
            finally:
                sampler.cancel()
                op.cancel()
                await m.close()
                rep.close()

        res = asyncio.run(main())
    kinds = [e.kind for e in m.events]
    assert "replanned" in kinds, [f"{e.kind}: {e.message}" for e in m.events]
    ev = next(e for e in m.events if e.kind == "replanned")
    assert ev.data["vehicles"] == ["uav1", "uav3"]
    if "replan_retry" not in kinds:  # in time: spliced ahead, the others flew on
        assert ev.data["splice_in_s"] > 0 and "paused" not in kinds, kinds
    else:  # a busy machine starved the planning process past the splice lead (12-17 s seen at
        # load 27): re-made from the fleet paused, as designed (its own scenario, in virtual
        # time: tests/test_vt_replan.py); the splice below is then checked on that re-plan
        assert kinds.index("replan_retry") < kinds.index("paused") < kinds.index("replanned")
    assert res.phase == "landed" and res.landed["uav1"] and res.landed["uav3"], res
    assert not res.landed["uav2"]  # still holding where it lost its link: reported, not landed
    assert min_pair_distance_m(true_pos) >= m.safety.d_safe_m
    # no jump at the splice: the commanded trajectories are C2 there; around it the flown
    # velocity changes as commanded (on the simulator's clock, module docstring), within the
    # tracking margin of the old bound (the 0.5 a_max + 1 it allowed on top of the trajectory's
    # a_max), and the telemetry is on the spliced trajectories
    t_splice = ev.data["t_splice_s"]
    a_track = 0.5 * box_prep().params.limits.a_max_mps2 + 1.0

    def around(tau: float) -> bool:
        return t_splice - 1.5 <= tau <= t_splice + AFTER_SPLICE_S

    for vid in CHECKED:
        old, new = before[vid], m.generators[vid].trajectory
        assert new is not old, vid
        for k in range(3):  # commanded: C2 at the splice (the re-plan crossed a process)
            a = old.position(t_splice) if k == 0 else old.derivative(t_splice, k)
            b = new.position(t_splice + 1e-6) if k == 0 else new.derivative(t_splice + 1e-6, k)
            assert float(np.linalg.norm(np.asarray(a) - np.asarray(b))) < 1e-3, (vid, k, a, b)
        rows = [r for r in flown[vid] if around(r[1])]
        t_sim = np.array([r[0] for r in rows])
        assert len(rows) > 20 and np.all(np.diff(t_sim) >= 0), (vid, len(rows))
        for t0, _, v0, c0 in rows:  # over >= WINDOW_S of the simulator's time
            j = int(np.searchsorted(t_sim, t0 + WINDOW_S))
            if j < len(rows):
                t1, _, v1, c1 = rows[j]
                resid = float(np.linalg.norm((v1 - v0) - (c1 - c0))) / (t1 - t0)
                assert resid <= a_track, (vid, t0, v0, v1, c0, c1)
        near = [r for r in tele[vid] if around(r[0])]
        assert len(near) > 20, (vid, len(near))
        err = max(float(np.linalg.norm(p - new.position(tau))) for tau, p in near)
        assert err < 1.0, (vid, err)
