"""The daemon's re-planner (daemon.service.replan_ops) in a real planning worker process: the flown
plan's scene is prepared once in the worker, a re-plan request built as fleet.mission.dropout
builds it
comes back as a checked ReplanResult, and one that cannot be made comes back as PlanningFailed
naming why (the fleet then pauses)."""

from __future__ import annotations

import asyncio
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from search_helpers import demo_plan

from daemon.service import PlanningFailed, PlanningWorker, WorkerReplanner
from planner.io import write_plan
from planner.mission import drop_keepout
from planner.params import ReplanParams


def _request(plan: Any, dropped: str, t_drop: float, t_s: float, ko_at: Any = None
             ) -> dict[str, Any]:
    done = {v.id: [c for c in v.captures if c.t_s <= (t_drop if v.id == dropped else t_s)]
            for v in plan.vehicles}
    states = {v.id: (v.trajectory.position(t_s), v.trajectory.derivative(t_s, 1),
                     v.trajectory.derivative(t_s, 2)) for v in plan.vehicles if v.id != dropped}
    vp = next(v for v in plan.vehicles if v.id == dropped)
    at = vp.trajectory.position(t_drop) if ko_at is None else ko_at
    return {"plan": plan, "done": done, "states": states, "t_splice_s": t_s,
            "dropped": [dropped], "keepouts": [drop_keepout(at, 0.0, ReplanParams())]}


@pytest.mark.slow
def test_replan_in_the_planning_worker(tmp_path: Path) -> None:
    plan = demo_plan()
    path = tmp_path / "demo.plan.json"
    write_plan(plan, path)
    worker = PlanningWorker()
    rp = ReplanParams(search_max_expansions=20, max_rounds=2, coverage_done=True)
    rep = WorkerReplanner(worker, str(path), 120.0, rp)

    async def main() -> None:
        await rep.warm()
        res = await rep(_request(plan, "uav2", 30.0, 34.0))
        assert sorted(res.trajectories) == ["uav1", "uav3"] and res.t_splice_s == 34.0
        assert res.coverage_done < res.coverage_reachable
        v1 = next(v for v in plan.vehicles if v.id == "uav1")
        p = v1.trajectory.position(34.0)
        with pytest.raises(PlanningFailed, match="uav1"):  # the column right beside uav1
            await rep(_request(plan, "uav2", 30.0, 34.0, ko_at=p + np.array([1.0, 0.0, 0.0])))

    try:
        asyncio.run(main())
    finally:
        worker.kill()
