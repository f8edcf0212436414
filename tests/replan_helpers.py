"""Shared fixtures of the re-plan tests: a short 3-vehicle plan around one box (about 30 s per
vehicle, so a flight on the simulated fleet stays short), its prepared scene, and the inputs of
``planner.mission.replan.replan`` for a vehicle dropping out at a given mission time."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Coroutine
from functools import lru_cache
from typing import Any

import numpy as np
from fly_helpers import wait_for
from scene_helpers import box_scene

from planner.mission import drop_keepout
from planner.params import PlannerParams, ReplanParams

LAUNCH = np.array([[-18.0, -18.0, 0.0], [0.0, -18.0, 0.0], [18.0, -18.0, 0.0]])
#: the re-plan's searches kept short (test time; the default is 200 expansions per search),
#: the coverage of the captures taken reported
#: the operator of ``keep_resuming``: a refused resume is tried again this much later (its pace)
OPERATOR_RETRY_S = 0.5
#: how long one of its waits lasts before it looks again (it runs until cancelled)
OPERATOR_WATCH_S = 600.0
REPLAN = ReplanParams(search_max_expansions=12, coverage_done=True)


@lru_cache(maxsize=1)
def scene() -> Any:
    return box_scene(30.0, (((0.0, 0.0), (8.0, 8.0, 8.0)),))


def params() -> PlannerParams:
    """Three rounds of one task each, with the cruise hop model (planner.search.hops): with
    "turn" round 3's one task went to uav2 again (with cruise: to uav3), so uav3 had no photo
    (16 photos on uav1 / uav2 only), and the re-plan tests need photos on every vehicle."""
    p = PlannerParams()
    return p.model_copy(update={
        "search": p.search.model_copy(update={"max_rounds": 3, "mission_time_budget_s": 20.0,
                                              "balance_slack_s": 5.0, "max_expansions": 8,
                                              "hop_model": "cruise"}),
        "allocation": p.allocation.model_copy(update={"iterations": 30})})


@lru_cache(maxsize=1)
def box_plan() -> Any:
    """uav1..uav3, 29-34 s each, captures until ~13.7 s, coverage ~0.24 (seed 5)."""
    from planner.mission import plan_mission

    return plan_mission(scene(), params(), 3, LAUNCH, 5, None)


@lru_cache(maxsize=1)
def box_prep() -> Any:
    from planner.mission import prepare

    return prepare(scene(), params())


def drop_inputs(plan: Any, dropped: str, t_drop_s: float, t_splice_s: float
                ) -> tuple[dict[str, list[Any]], dict[str, tuple[Any, Any, Any]], list[Any]]:
    """(done, states, keepouts) as the fleet builds them: the dropped vehicle's captures until
    the drop, the others' until the splice; the others' planned states at the splice; the
    dropped vehicle's column at its planned position at the drop."""
    vps = {v.id: v for v in plan.vehicles}
    done = {vid: [c for c in v.captures if c.t_s <= (t_drop_s if vid == dropped else t_splice_s)]
            for vid, v in vps.items()}
    states = {vid: (v.trajectory.position(t_splice_s), v.trajectory.derivative(t_splice_s, 1),
                    v.trajectory.derivative(t_splice_s, 2))
              for vid, v in vps.items() if vid != dropped}
    ko = drop_keepout(vps[dropped].trajectory.position(t_drop_s), 0.0, REPLAN)
    return done, states, [ko]


def coverage_planned(captures: list[Any]) -> float:
    """The planner's coverage (box scene) of plan captures (``Capture``: pos_enu, yaw_rad,
    gimbal_pitch_rad)."""
    recon = box_prep().recon.copy()
    for c in captures:
        recon.commit(np.asarray(c.pos_enu), float(c.yaw_rad), float(c.gimbal_pitch_rad))
    return float(recon.coverage_fraction())


def coverage_taken(manifest: list[dict[str, Any]]) -> float:
    """The planner's coverage (box scene) of the captures a flight took (its capture manifest:
    rows with camera_result ok or virtual, at their planned poses)."""
    recon = box_prep().recon.copy()
    for r in manifest:
        if r["camera_result"] in ("ok", "virtual"):
            recon.commit(np.array([r["planned_e_m"], r["planned_n_m"], r["planned_u_m"]]),
                         math.radians(r["planned_heading_deg"]),
                         math.radians(r["gimbal_pitch_deg"]))
    return float(recon.coverage_fraction())


def full_coverage(plan: Any) -> float:
    """What the full fleet's plan reaches (every vehicle's captures)."""
    return coverage_planned([c for v in plan.vehicles for c in v.captures])


def min_pair_distance_m(true_pos: list[np.ndarray]) -> float:
    """The least distance between any two vehicles over samples of (n, 3) true ENU positions."""
    n = true_pos[0].shape[0]
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    return min(float(min(np.linalg.norm(p[i] - p[j]) for i, j in pairs)) for p in true_pos)


def keep_resuming(m: Any, resumes: list[float] | None = None) -> Coroutine[Any, Any, None]:
    """The operator of the real-time re-plan flights: on a loaded machine the dead-man may hold
    the fleet (a ground stall); the operator resumes, as the README says, and nothing else is
    done for the fleet (the stall times are appended to ``resumes``). Cancel it to stop."""
    def last() -> Any:
        return next((e for e in reversed(m.events) if e.kind in (
            "deadman_stall", "resumed", "resume_failed")), None)

    def held() -> bool:
        ev = last()
        return m.phase == "paused" and ev is not None and ev.kind != "resumed"

    async def run() -> None:
        while True:
            # woken by the mission's events and telemetry (fly_helpers.wait_for); the guard
            # only bounds one wait: the operator stays until cancelled
            if not await wait_for(m, held, OPERATOR_WATCH_S):
                continue
            ev = last()
            try:
                m.resume()
            except Exception:  # not yet resumable: the operator tries again at its own pace
                await asyncio.sleep(OPERATOR_RETRY_S)
                continue
            if resumes is not None and ev is not None:
                resumes.append(ev.t_s)
            # until the resume ended (resumed, or failed: the loop looks again)
            await wait_for(m, lambda ev=ev: last() is not ev or m.phase != "paused",
                           OPERATOR_WATCH_S)
    return run()
