"""The refinement of a re-plan stopped by its work budget (issue 14, part 2).

A re-plan must be ready within the splice lead (``FlightTolerances.replan_splice_lead_s``, a few
seconds), so its searches have a small work budget (``ReplanParams.max_expansions_total``). The
remaining vehicles first fly their own planned paths (up to their last own capture, often minutes
ahead), so the re-allocated work can wait: when a re-plan stops on its budget, a second one
(``ReplanParams.refine_max_expansions_total``) is made from the trajectories now flown, spliced
``replan_refine_lead_s`` of mission time after the first is applied. It keeps the first one's
path up to its last capture and adds searches after it, with every guarantee of a re-plan
(continuity at its splice, d_safe + margin, the keep-outs, the captures taken counted).

It is applied only when it arrives before its splice time and nothing changed in between (the
same vehicles, the trajectories it started from still flown, the fleet executing); otherwise the
first re-plan flies on (no pause) and an event says why. It is given up (cancelled) when the
fleet leaves EXECUTING (return, pause, landing) or after ``replan_refine_lead_s`` (at most 90 %
of ``replan_timeout_s``, so the re-planner never stops its worker for it). Events:
``replan_refine_started``, ``replan_refined`` (the figures of the refinement),
``replan_refine_dropped``.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
from typing import TYPE_CHECKING

import numpy as np

from fleet.mission.replan_apply import _apply, _captures_done, _remaining

if TYPE_CHECKING:
    from fleet.mission.core import MissionCore as FleetMission
    from planner.mission import ReplanResult

log = logging.getLogger(__name__)
_WATCH_S = 0.5  # how often the fleet's phase is looked at while the refinement is made
_CALL_SHARE = 0.9  # of the re-planner's own timeout (past it, it stops its worker)


def _wanted(m: FleetMission, res: ReplanResult) -> bool:
    """Does a just applied re-plan get a refinement (stopped by its budget, one configured)?"""
    rp = None if m.replanner is None else m.replanner.rp
    return (rp is not None and rp.refine_max_expansions_total is not None
            and rp.refine_max_expansions_total > rp.max_expansions_total
            and res.stop_reason.startswith("re-plan work budget"))


async def refine(m: FleetMission, vid: str) -> None:
    """One refinement after ``vid``'s re-plan (see the module docstring); never raises but for
    cancellation."""
    rest = [r for r in _remaining(m) if m.vehicles[r].link_ok and m.ctl_ok[r]]
    if not rest or m.phase != "executing" or m.clock.paused:
        return
    rep = m.replanner
    if rep is None:
        return
    rp = rep.rp
    t_s = m.clock.state().tau_s + m.tol.replan_refine_lead_s
    flown = {r: m.generators[r].trajectory for r in rest}
    if any(t_s >= float(t.duration_s) for t in flown.values()):
        return  # a vehicle ends its flight before: nothing to add
    states = {r: (np.asarray(t.position(t_s)), np.asarray(t.derivative(t_s, 1)),
                  np.asarray(t.derivative(t_s, 2))) for r, t in flown.items()}
    dropped = dict(m.dropped)
    plan = dataclasses.replace(m.plan, vehicles=[m.vplans[v] for v in m.ids])
    request = {"plan": plan, "done": _captures_done(m, rest, t_s), "states": states,
               "t_splice_s": t_s, "dropped": sorted(m.dropped), "keepouts": list(m.keepouts),
               "params": rp.model_copy(update={
                   "max_expansions_total": rp.refine_max_expansions_total})}
    m.emit("replan_refine_started", f"refining the re-plan of {', '.join(rest)} from mission "
           f"time {t_s:.1f} s", vehicles=rest, t_splice_s=t_s)
    # cancelled (not timed out by the re-planner, which would stop its worker) once useless
    task = asyncio.ensure_future(rep(request))
    limit_s = min(m.tol.replan_refine_lead_s, _CALL_SHARE * m.tol.replan_timeout_s)
    t_end = m.clock.now_s() + limit_s
    try:
        while not task.done():
            if m.phase != "executing" or m.clock.now_s() >= t_end:
                task.cancel()
                _dropped(m, vid, f"the fleet is {m.phase}" if m.phase != "executing" else
                         f"not ready within {limit_s:.0f} s")
                return
            await asyncio.wait({task}, timeout=_WATCH_S)
        res = task.result()
    except Exception as err:  # the first re-plan flies on
        _dropped(m, vid, f"{type(err).__name__}: {err}")
        return
    finally:
        if not task.done():
            task.cancel()
        with contextlib.suppress(asyncio.CancelledError, Exception):
            await task
    why: str | None = None
    if m.clock.state().tau_s >= t_s - 1.0 / m.tol.setpoint_rate_hz:
        why = f"it missed its splice time {t_s:.1f} s"
    elif m.phase != "executing" or m.clock.paused:
        why = f"the fleet is {m.phase}"
    elif dict(m.dropped) != dropped or any(m.generators[r].trajectory is not t
                                           for r, t in flown.items()):
        why = "the fleet changed while it was made"
    if why is not None:
        _dropped(m, vid, why)
        return
    _apply(m, res)
    m.replans.append(res.summary())
    m.emit("replan_refined", f"refined the re-plan of {', '.join(sorted(res.trajectories))}: "
           f"{res.added_time_s:+.0f} s, coverage {res.coverage_reachable:.1%} reachable "
           f"(full plan {res.coverage_full:.1%})", level=logging.WARNING, **res.summary(),
           splice_in_s=round(res.t_splice_s - m.clock.state().tau_s, 3))


def _dropped(m: FleetMission, vid: str, why: str) -> None:
    m.emit("replan_refine_dropped", f"no refinement of the re-plan after {vid} left: {why}; "
           "the re-plan flies on", vid, logging.WARNING, reason=why)


__all__ = ["refine"]
