"""A vehicle drops out of a mission split into sorties (issue 14, parts 1 and 2).

In flight (``in_flight``, from fleet.mission.dropout._drop_vehicle): the dropped vehicle leaves
as in any mission (no setpoints, Hold or Land, its keep-out column); the remaining vehicles keep
flying their own legs of the current sortie k (they were planned separated from each other and
return to their start points at the planned times). When their legs come within the planned
separation of the dropped vehicle's column before the end of the sortie, the fleet pauses
instead (the operator decides: ``return`` brings every vehicle home, ending the mission).
The in-flight re-plan of sortie k's unvisited tasks (fleet.mission.dropout's splice) is not
made in a sortie mission: all of the dropped vehicle's unflown work waits for SWAP.

In SWAP (``resplit``, from fleet.mission.sorties._swap, every vehicle on the ground: no splice):
the dropped vehicle's captures from its drop on (the unsplit mission time where it left sortie
k) are re-allocated to the remaining vehicles' later sorties, re-split so that every sortie
fits the usable battery with the reserve, sorties appended when needed
(planner.mission.sortie_replan.replan_sorties). It runs in the planning worker when the mission
has one (``FleetMission.replanner``, a fleet.mission.replanner._Replanner, which prepared the
plan's scene), else inline with ``FleetMission.sortie_context``
(a planner.mission.SortieContext: the caller's checker; tests, a synthetic scene); with neither,
or when it fails, an event says so and the remaining sorties fly as planned without the dropped
vehicle (its captures are then not flown). The result replaces the sorties not flown yet
(``SortieRun.plans``), is written as ``plan_resplit.json`` in the mission directory (the plan file
with the re-split sorties, each recording ``replan``) and in ``sorties.json`` (``replans``), and
an event ``sortie_replanned`` (and the status' ``dropout.sortie_replans``) says what it costs:
added sorties and mission time, captures re-allocated and unreachable, coverage (share of the
remaining captures) now reachable. The operator accepts it with ``resume`` and refuses it with
``return`` (or ``land``): the mission ends in SWAP.

Limits: a vehicle that drops out of a re-split sortie has its own unflown work re-split again,
not the pieces of another dropped vehicle's work it carried (those are not flown).
A dropped vehicle is never armed again in this mission (``flying``: the dropped vehicles and those
with nothing to fly in the sortie take no part in its take-off, offboard, hover, preflight and
battery checks). Re-admitting it for a later sortie is not built.
"""

from __future__ import annotations

import asyncio
import logging
from pathlib import Path
from typing import Any

#: a planner.mission.SortieReplan (the planner's re-split is imported when first needed: the
#: fleet's import stays as light as before, the daemon imports it on ``start``)
SortieReplan = Any

#: a fleet.mission.core.MissionCore (not imported: it imports fleet.mission.sorties, which
#: imports this module, and the import graph has no circles, tests/test_import_graph.py)
MissionCore = Any

log = logging.getLogger(__name__)
_PLAN_FILE = "plan_resplit.json"
#: ``MissionCore.dropped`` reason of a vehicle's own battery return (fleet.mission.battery_return)
_BATTERY_RETURN_REASON = "battery below plan"


def _pending(m: MissionCore) -> list[str]:
    """Dropped vehicles (not on their own battery return) whose work is not re-split yet; none
    in a plan without sorties, where the in-flight re-plan (fleet.mission.dropout) takes a
    dropped vehicle's work (``SortieRun.has_sorties``, as ``drop_vehicle``)."""
    if not m.sorties.has_sorties:
        return []
    return [vid for vid, d in m.dropped.items() if d.get("reason") != _BATTERY_RETURN_REASON
            and vid not in m.sorties.resplit_done]


def _from_s(m: MissionCore, vid: str) -> float:
    """The unsplit mission time where ``vid`` left the current sortie (its link loss or its
    drop, mapped through the sortie's span and the hover before it)."""
    s = m.sorties
    d = m.dropped[vid]
    tau = min(float(m.link_lost_tau.get(vid, d.get("t_s", 0.0))), float(d.get("t_s", 0.0)))
    if s.index >= len(s.meta):
        return 0.0
    meta = s.meta[s.index]
    if meta.replan is not None and meta.replan.get("appended"):
        # a sortie the re-split added: none of its own unsplit work is left
        return float(s.source_plan.vehicle(vid).trajectory.duration_s)
    a, b = meta.plan_span_s
    return float(min(max(a + tau - meta.wait_s, a), b))


def _in_flight(m: MissionCore, vid: str, conflict: bool) -> None:
    """After ``vid`` left during a sortie (see the module docstring): the others fly on, or the
    fleet pauses when ``conflict`` (their legs come near its column)."""
    m.sorties.drop_from_s[vid] = _from_s(m, vid)
    rest = [r for r in m.ids if r not in m.dropped]
    if rest:
        m.duration_s = max(float(m.generators[r].trajectory.duration_s) for r in rest)
    if conflict:
        m.emit("replan_failed", f"{vid} left the mission: the others' legs of this sortie pass "
               "its position; the fleet holds ('return' brings every vehicle home)", vid,
               logging.ERROR, reason="its column is on the others' legs")
        m.pause("dropout: the others' legs pass its position")
        return
    m.emit("sortie_dropout", f"{vid} left sortie {m.sorties.index + 1}: the others fly their "
           "own legs of it; its work from here on is re-planned in SWAP", vid, logging.WARNING,
           from_s=round(m.sorties.drop_from_s[vid], 3), remaining=rest)


def _keepouts(m: MissionCore, vids: list[str]) -> list[Any]:
    out = []
    for vid in vids:
        pv = m.vehicles[vid].pos_vel_enu()
        if pv is not None:
            out.append(m.keepout_at(pv[0]))
    return out


async def _resplit(m: MissionCore) -> None:
    """Re-split the sorties after the current one for every pending dropped vehicle (see the
    module docstring); never raises but for cancellation."""
    s = m.sorties
    for vid in _pending(m):
        s.resplit_done.add(vid)
        plan = s.source_plan
        request = {"plan": plan, "dropped": vid, "next_sortie": s.index + 1,
                   "from_s": s.drop_from_s.get(vid, 0.0),
                   "keepouts": _keepouts(m, list(m.dropped))}
        m.emit("sortie_replan_started", f"re-planning {vid}'s work of sorties "
               f"{s.index + 1}-{s.n} for {', '.join(r for r in m.ids if r not in m.dropped)}",
               vid, from_s=round(request["from_s"], 3))
        try:
            res = await _run(m, request)
        except Exception as err:  # any re-planner's (the daemon's worker: PlanningFailed)
            m.emit("sortie_replan_failed", f"no re-plan of {vid}'s sorties: {err}; the "
                   "others fly their own sorties (its captures are not flown)", vid,
                   logging.ERROR, reason=str(err))
            continue
        _apply(m, res)
        await _save(m, res)


async def _run(m: MissionCore, request: dict[str, Any]) -> SortieReplan:
    from planner.mission import replan_sorties

    if m.replanner is not None:
        res: SortieReplan = await asyncio.wait_for(m.replanner.resplit(request),
                                                   m.tol.replan_timeout_s)
        return res
    ctx = m.sortie_context
    if ctx is None:
        raise RuntimeError("no planner (no planning worker, no sortie context)")
    return replan_sorties(request["plan"], request["dropped"], request["next_sortie"],
                          request["from_s"], ctx, request["keepouts"])


def _apply(m: MissionCore, res: SortieReplan) -> None:
    s = m.sorties
    k = s.index + 1
    s.source_plan = res.plan
    s.meta = list(res.plan.sorties or [])
    s.plans = s.plans[:k] + res.plan.sortie_plans()[k:]
    summary = res.summary()
    s.replans.append(summary)
    m.replans.append({"kind": "sorties", **summary})
    m.emit("sortie_replanned", f"re-planned {res.dropped}'s work: {res.captures_reallocated} "
           f"captures to {', '.join(sorted({v for v, _ in res.assigned.values()})) or 'none'}"
           f", {res.captures_unreachable} unreachable; {res.added_sorties:+d} sorties "
           f"({len(s.plans)} in all), {res.added_time_s:+.0f} s, coverage "
           f"{res.coverage_reachable:.1%} of the remaining captures reachable; 'resume' flies "
           "it, 'return' ends the mission here", res.dropped, logging.WARNING, **summary)


async def _save(m: MissionCore, res: SortieReplan) -> None:
    if m.recorder is None:
        return
    from planner.io import write_plan

    path = Path(m.recorder.dir) / _PLAN_FILE
    try:
        await asyncio.to_thread(write_plan, res.plan, path)
    except OSError as err:
        m.emit("swap_not_saved", f"cannot write {path.name}: {err}", level=logging.ERROR)


def _flying(m: MissionCore) -> list[str]:
    """The vehicles that fly the current sortie (not dropped, in its plan)."""
    present = {v.id for v in m.sorties.current.vehicles}
    return [vid for vid in m.ids if vid not in m.dropped and vid in present]


