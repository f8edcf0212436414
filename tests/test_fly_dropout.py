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
the splice lead, its designed retry from the fleet paused), the splice from telemetry
(the velocity changes within the acceleration limit, the vehicles track the spliced
trajectories), no pair of the three (simulator truth) closer than d_safe, the two land.
"""

from __future__ import annotations

import asyncio
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import QUICK_SIM, fleet_for, safety, sim_for, tolerances, wait_for
from replan_helpers import REPLAN, box_plan, box_prep, keep_resuming, min_pair_distance_m, scene
from sim_helpers import free_base_port

from fleet.mission import FleetMission, LocalReplanner
from planner.frames import geodetic_to_enu

T_LINK_DROP_S = 1.0  # mission time
SPLICE_LEAD_S = 4.0  # mission time from the re-plan's request to its splice
AFTER_SPLICE_S = 2.5  # telemetry kept this long past the splice (mission time), then land


@pytest.mark.slow
def test_a_replan_from_the_planning_process_is_spliced_in_without_a_jump() -> None:
    plan = box_plan()
    # the dead-man is not under test here: on this shared 2-core machine a 0.5 s stall of the
    # loop happens, and its Hold of every vehicle is another test's subject
    tol = tolerances(dropout_link_timeout_s=1.0, replan_splice_lead_s=SPLICE_LEAD_S,
                     deadman_stall_s=2.0)
    base = free_base_port(3)
    with sim_for(plan, base, params=QUICK_SIM) as sim:  # neither takeoff nor landing is tested
        m = FleetMission(plan, fleet_for(3, base), tol, safety())
        rep = LocalReplanner(plan, REPLAN, scene=scene())  # a spawned planning process
        m.replanner = rep
        true_pos: list[np.ndarray] = []  # (3, 3) per sample: every vehicle, simulator truth
        tele: dict[str, list[tuple[float, float, np.ndarray, np.ndarray]]] = {
            "uav1": [], "uav3": []}  # (mono, tau, pos, vel) from MAVSDK telemetry

        async def sample() -> None:
            seen: dict[str, Any] = {}
            while True:
                true_pos.append(np.array([geodetic_to_enu(
                    np.asarray(sim.vehicle(v).true_state().lla), plan.origin)
                    for v in ("uav1", "uav2", "uav3")]))
                tau = m.clock.state().tau_s
                for vid, out in tele.items():
                    pv = m.vehicles[vid].pos_vel_enu()
                    if pv is not None and (vid not in seen or not np.array_equal(seen[vid],
                                                                               pv[0])):
                        seen[vid] = pv[0].copy()
                        out.append((time.monotonic(), tau, pv[0].copy(), pv[1].copy()))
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
                return await asyncio.wait_for(task, 180.0)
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
    # no jump at the splice, from telemetry: around the splice time the velocity changes within
    # the acceleration limit and the vehicles stay on the spliced trajectories
    t_splice = ev.data["t_splice_s"]
    a_max = 1.5 * box_prep().params.limits.a_max_mps2 + 1.0
    for vid, rows in tele.items():
        near = [r for r in rows if t_splice - 1.5 <= r[1] <= t_splice + AFTER_SPLICE_S]
        assert len(near) > 20, (vid, len(near))
        traj = m.generators[vid].trajectory
        mono = np.array([r[0] for r in near])
        for t0, _, _, v0 in near:  # velocity change over >= 0.3 s windows
            j = int(np.searchsorted(mono, t0 + 0.3))
            if j < len(near):
                t1, v1 = near[j][0], near[j][3]
                assert float(np.linalg.norm(v1 - v0)) / (t1 - t0) <= a_max, (vid, t0, v0, v1)
        err = max(float(np.linalg.norm(p - traj.position(tau))) for _, tau, p, _ in near)
        assert err < 1.0, (vid, err)
