"""The daemon's re-planner (daemon.service.replan_ops.attach_replanner: the fleet's
LocalReplanner over the daemon's planning worker, daemon.service.replan_ops.WorkerPlanningExecutor)
in a real planning worker process: the flown plan's scene is prepared once in the worker (read
from the plan file there), a re-plan request built as fleet.mission.dropout builds it comes back
as a checked ReplanResult, one that cannot be made comes back as PlanningFailed naming why (the
fleet then pauses); a sortie mission's re-split request built as fleet.mission.sortie_dropout
builds it comes back as a SortieReplan, also after the worker process was restarted (the scene
is prepared again)."""

from __future__ import annotations

import asyncio
import dataclasses
import math
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from search_helpers import demo_prep, demo_scene, small_params

from daemon.config import ReconfleetConfig
from daemon.service import (
    InlineWorker,
    PlanningFailed,
    PlanningWorker,
    WorkerPlanningExecutor,
    attach_replanner,
)
from fleet.mission import LocalReplanner
from planner.io import write_plan
from planner.mission import drop_keepout, split_prepared
from planner.params import BatteryParams, ReplanParams
from planner.yardstick import plan_params

#: the demo plan's flights (108-150 s) need two sorties of this battery (the re-split's test)
BATTERY = BatteryParams(capacity_wh=9.0, reserve_pct=20.0, cut_step_s=2.0, swap_s=60.0)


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


class _Flown:
    """What attach_replanner needs of a MissionHandle (its ``replanner`` slot)."""

    replanner: Any = None


def test_attach_replanner_only_with_dropouts_on() -> None:
    worker = PlanningWorker()  # never started: attaching runs nothing
    cfg = ReconfleetConfig()
    m = _Flown()
    assert attach_replanner(m, worker, "p.json", cfg) is None and m.replanner is None  # type: ignore[arg-type]
    on = cfg.model_copy(update={"flight": cfg.flight.model_copy(
        update={"dropout_link_timeout_s": 5.0})})
    rep = attach_replanner(m, worker, "p.json", on)  # type: ignore[arg-type]
    assert isinstance(rep, LocalReplanner) and m.replanner is rep
    assert isinstance(rep.executor, WorkerPlanningExecutor)
    assert rep.executor.timeout_s == on.flight.replan_timeout_s
    rep.close()  # leaves the daemon's worker alone


def test_the_executor_over_the_inline_worker() -> None:
    """The same executor over a VT daemon's InlineWorker: a job's result, a job's error as
    PlanningFailed naming it."""
    ex = WorkerPlanningExecutor(InlineWorker(), 1.0)

    async def main() -> None:
        assert await ex.run(math.hypot, 3.0, 4.0) == 5.0
        with pytest.raises(PlanningFailed, match="math domain error"):
            await ex.run(math.sqrt, -1.0)

    asyncio.run(main())
    ex.close()


@pytest.fixture(scope="module")
def plan() -> Any:
    """search_helpers' short demo plan, with the cruise hop model (planner.search.hops): its
    vehicles fly 150 / 108 / 115 s, which BATTERY splits into two sorties; with "turn" the short
    plan's 109 / 102 / 76 s gave no two sorties at any capacity tried (7-8.5 Wh: one sortie;
    6.5 Wh: sortie 2 cannot fly any of the rest)."""
    from planner.mission import plan_mission

    return plan_mission(demo_scene(), small_params(hop_model="cruise"), 3, None, 7, None)


@pytest.fixture(scope="module")
def worker() -> Iterator[PlanningWorker]:
    """One planning worker process for this module's tests, as the daemon has one."""
    w = PlanningWorker()
    yield w
    w.kill()


@pytest.mark.slow
def test_replan_in_the_planning_worker(tmp_path: Path, plan: Any, worker: PlanningWorker
                                       ) -> None:
    path = tmp_path / "demo.plan.json"
    write_plan(plan, path)
    rp = ReplanParams(search_max_expansions=20, max_rounds=2, coverage_done=True)
    rep = LocalReplanner(str(path), rp, executor=WorkerPlanningExecutor(worker, 120.0))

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
        rep.close()


@pytest.mark.slow
def test_resplit_in_the_planning_worker(tmp_path: Path, plan: Any, worker: PlanningWorker
                                        ) -> None:
    plan = dataclasses.replace(plan, params={**plan.params,
                                             "battery": BATTERY.model_dump(mode="json")})
    split = split_prepared(plan, plan_params(plan), demo_prep())
    assert split.sorties is not None and len(split.sorties) == 2
    path = tmp_path / "split.plan.json"
    write_plan(split, path)
    a, b = split.sorties[0].plan_span_s
    from_s = b - 6.0  # uav2 leaves late in sortie 1: its work of sortie 2 is re-split
    at = split.vehicle("uav2").trajectory.position(from_s)
    req = {"plan": split, "dropped": "uav2", "next_sortie": 1, "from_s": from_s,
           "keepouts": [drop_keepout(at, 0.0, ReplanParams())]}
    rep = LocalReplanner(str(path), executor=WorkerPlanningExecutor(worker, 120.0))

    async def main() -> None:
        await rep.warm()
        res = await rep.resplit(req)
        assert res.dropped == "uav2" and res.plan.sorties is not None
        assert res.plan.sorties[0].plan_span_s == (a, b)  # flown: unchanged
        assert res.plan.sorties[1].replan is not None
        assert res.plan.sorties[1].replan["dropped"] == "uav2"
        assert res.captures_reallocated > 0
        assert {v for v, _ in res.assigned.values()} <= {"uav1", "uav3"}
        worker.kill()  # as a timed-out call does: the restarted worker has no prepared scene
        # so the next call prepares it again before it re-splits (and names the bad vehicle)
        with pytest.raises(PlanningFailed, match="not a vehicle"):
            await rep.resplit({**req, "dropped": "uav9"})

    try:
        asyncio.run(main())
    finally:
        rep.close()
