"""A vehicle whose battery falls below the plan returns alone and its tasks are re-planned
(issue 14: sorties' live battery and part 2's dropout), on the simulated fleet over real
MAVSDK/UDP on 127.0.0.1.

uav2 of three (the short box plan of tests/replan_helpers.py, planned with a battery) reports a
battery far below the energy model early in the mission: it flies its own planned return (Hold,
climb to a transit altitude above the others' plans, level, descend over its launch point) and
lands there; uav1 and uav3 fly on (no fleet-wide return) and, while it flies home, are
re-planned around the columns its return climbs and descends in; all three land, never closer
than d_safe (simulator truth)."""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import fleet_for, safety, sim_for, tolerances, wait_for
from replan_helpers import REPLAN, box_plan, scene

from daemon.cli.processes import free_udp_base
from fleet.mission import FleetMission, LocalReplanner
from planner.frames import geodetic_to_enu
from planner.params import BatteryParams

IDS = ("uav1", "uav2", "uav3")


@pytest.mark.slow
def test_low_battery_vehicle_returns_alone_and_the_others_take_its_tasks() -> None:
    plan = box_plan()
    plan = dataclasses.replace(plan, params={**plan.params, "battery": BatteryParams(
        capacity_wh=20.0, live_margin_pct=10.0).model_dump()})
    base = free_udp_base(3)
    # the dead-man is not under test here: on this shared 2-core machine a 0.5 s stall of the
    # loop happens, and its Hold of every vehicle is another test's subject
    tol = tolerances(replan_splice_lead_s=4.0, deadman_stall_s=2.0)
    true_pos: list[np.ndarray] = []
    with sim_for(plan, base) as sim:
        m = FleetMission(plan, fleet_for(3, base), tol, safety())
        rep = LocalReplanner(plan, REPLAN, scene=scene())
        m.replanner = rep

        async def sample() -> None:
            while True:
                true_pos.append(np.array([geodetic_to_enu(np.asarray(
                    sim.vehicle(v).true_state().lla), plan.origin) for v in IDS]))
                await asyncio.sleep(0.05)

        async def operator() -> None:
            """On a loaded machine the dead-man may hold the fleet (a ground stall): the
            operator resumes, as the README says; nothing else is done for the fleet."""
            while True:
                await asyncio.sleep(0.5)
                last = next((e for e in reversed(m.events) if e.kind in (
                    "deadman_stall", "resumed", "resume_failed")), None)
                if m.phase == "paused" and last is not None and last.kind != "resumed":
                    with contextlib.suppress(Exception):  # not yet resumable: try again
                        m.resume()

        async def main() -> Any:
            await rep.warm()
            await m.connect()
            await m.preflight()
            task = asyncio.create_task(m.run())
            sampler = asyncio.create_task(sample())
            op = asyncio.create_task(operator())
            try:
                assert await wait_for(lambda: m.mission_time_s >= 1.0 or task.done(), 60.0)
                sim.vehicle("uav2").low_battery(60.0)  # far below the model's ~98 %
                return await asyncio.wait_for(task, 180.0)
            finally:
                sampler.cancel()
                op.cancel()
                await m.close()
                rep.close()

        res = asyncio.run(main())
    msgs = [f"{e.kind}: {e.message}" for e in m.events]
    ev = {e.kind: e for e in reversed(m.events)}
    assert ev["battery_below_plan"].vehicle_id == "uav2" and ev["battery_below_plan"].data[
        "alone"], msgs
    assert ev["battery_return"].vehicle_id == "uav2" and ev["battery_return"].data["separated"]
    assert "replanned" in ev, msgs
    assert ev["replanned"].data["vehicles"] == ["uav1", "uav3"]
    assert ev["battery_return"].t_s < ev["replanned"].t_s  # re-planned while it flew home
    assert ev["battery_return_landed"].data["launch_offset_m"] < 1.5
    phases = [e.data.get("phase") for e in m.events if e.kind == "phase"]
    assert "returning" not in phases, phases  # no fleet-wide return
    assert res.phase == "landed" and all(res.landed.values()), res
    d_min = min(float(np.min([np.linalg.norm(p[i] - p[j]) for i, j in ((0, 1), (0, 2), (1, 2))]))
                for p in true_pos)
    assert d_min >= m.safety.d_safe_m, d_min
