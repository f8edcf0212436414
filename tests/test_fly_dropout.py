"""A vehicle drops out for good and the others are re-planned (issue 14, part 2), flown on the
simulated fleet over real MAVSDK/UDP on 127.0.0.1 (free ports: tests/sim_helpers.free_base_port).

uav2 of three loses its link for good early in a short plan (box scene, ~30 s per vehicle); after
``dropout_link_timeout_s`` it leaves the mission, the planner re-allocates its coverage to uav1 and
uav3 (a thread here; the daemon uses its planning worker), the new trajectories are spliced in
``replan_splice_lead_s`` ahead. Checked: the two finish and land with coverage >= 90 % of what
the full plan reaches (the planner's coverage, taken captures only); no pair of the three (the
dropped one included, true positions from the simulator) is ever closer than d_safe; the splice
shows no jump in telemetry (velocity changes within the acceleration limit, the vehicles track
the spliced trajectories through the splice).
"""

from __future__ import annotations

import asyncio
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import fleet_for, safety, sim_for, tolerances, wait_for
from replan_helpers import REPLAN, box_plan, box_prep, scene
from sim_helpers import free_base_port

from fleet.mission import FleetMission, LocalReplanner
from planner.frames import geodetic_to_enu

T_LINK_DROP = 3.0  # mission time


def _coverage(rows: list[Any], planned: bool) -> float:
    recon = box_prep().recon.copy()
    for r in rows:
        if planned:
            recon.commit(np.asarray(r.pos_enu), float(r.yaw_rad), float(r.gimbal_pitch_rad))
        else:
            recon.commit(np.array([r["planned_e_m"], r["planned_n_m"], r["planned_u_m"]]),
                         math.radians(r["planned_heading_deg"]),
                         math.radians(r["gimbal_pitch_deg"]))
    return float(recon.coverage_fraction())


@pytest.mark.slow
def test_one_of_three_loses_its_link_for_good_and_the_other_two_finish_its_work() -> None:
    plan = box_plan()
    tol = tolerances(dropout_link_timeout_s=2.0, replan_splice_lead_s=4.0)
    base = free_base_port(3)
    with sim_for(plan, base) as sim:
        m = FleetMission(plan, fleet_for(3, base), tol, safety())
        rep = LocalReplanner(plan, REPLAN, scene=scene())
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

        async def operator() -> None:
            """On a loaded machine the dead-man may hold the fleet (a ground stall): the
            operator resumes, as the README says; nothing else is done for the fleet."""
            while True:
                await asyncio.sleep(0.5)
                last = next((e for e in reversed(m.events) if e.kind in (
                    "deadman_stall", "resumed", "resume_failed")), None)
                if m.phase == "paused" and last is not None and last.kind != "resumed":
                    try:
                        m.resume()
                        stalls.append(last.t_s)
                    except Exception:  # not yet resumable (offboard re-entry): try again
                        pass

        stalls: list[float] = []

        async def main() -> Any:
            await rep.warm()
            await m.connect()
            await m.preflight()
            task = asyncio.create_task(m.run())
            sampler = asyncio.create_task(sample())
            op = asyncio.create_task(operator())
            try:
                assert await wait_for(lambda: m.mission_time_s >= T_LINK_DROP or task.done(),
                                      60.0)
                sim.vehicle("uav2").link_drop(100_000.0)  # for good
                assert await wait_for(lambda: any(e.kind in ("replanned", "replan_failed")
                                                  for e in m.events) or task.done(), 60.0)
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
    assert ev.data["vehicles"] == ["uav1", "uav3"] and ev.data["splice_in_s"] > 0
    assert "paused" not in kinds  # the others flew on (a dead-man stall emits no "paused")
    assert res.phase == "landed" and res.landed["uav1"] and res.landed["uav3"], res
    assert not res.landed["uav2"]  # still holding where it lost its link: reported, not landed
    # coverage: what was taken against what the full fleet would have reached
    full = _coverage(plan.vehicles[0].captures + plan.vehicles[1].captures
                     + plan.vehicles[2].captures, planned=True)
    flown = _coverage([r for r in m.captures.manifest if r["camera_result"] in ("ok", "virtual")],
                      planned=False)
    assert flown >= 0.9 * full, (flown, full, ev.data)
    # separation over the whole flight, the dropped vehicle included (simulator truth)
    d_min = min(float(np.min([np.linalg.norm(p[i] - p[j]) for i, j in ((0, 1), (0, 2), (1, 2))]))
                for p in true_pos)
    assert d_min >= m.safety.d_safe_m, d_min
    # no jump at the splice, from telemetry: around the splice time the velocity changes within
    # the acceleration limit and the vehicles stay on the spliced trajectories
    t_splice = ev.data["t_splice_s"]
    a_max = 1.5 * box_prep().params.limits.a_max_mps2 + 1.0
    for vid, rows in tele.items():
        near = [r for r in rows if t_splice - 1.5 <= r[1] <= t_splice + 2.5]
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
