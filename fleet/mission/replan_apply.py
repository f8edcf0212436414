"""Applying a re-plan to the flying fleet (issue 14, part 2): the vehicles still in the
mission, the captures the coverage bookkeeping counts, and the swap of the re-planned
trajectories and captures (fleet.mission.dropout, fleet.mission.refine)."""

from __future__ import annotations

import dataclasses
import logging
import math
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from fleet.mission.core import MissionCore as FleetMission
    from planner.mission import ReplanResult

log = logging.getLogger(__name__)


def _remaining(m: FleetMission) -> list[str]:
    """The vehicles not dropped, in the mission's order."""
    return [vid for vid in m.ids if vid not in m.dropped]


def _captures_done(m: FleetMission, rest: list[str], t_s: float) -> dict[str, list[Any]]:
    """Per vehicle, the captures the coverage bookkeeping counts: triggered and not failed
    (manifest), for a dropped vehicle none after its link was lost, for the re-planned ones also
    those still due before the splice time ``t_s`` (they fly the old plan until then)."""
    failed = {(r["vehicle"], r["planned_time_s"]) for r in m.captures.manifest
              if r["camera_result"] not in ("ok", "virtual")}
    done: dict[str, list[Any]] = {}
    for r, vc in m.captures.per_vehicle.items():
        lost = m.link_lost_tau.get(r, math.inf)
        caps = [c for c in vc.captures[:vc.next_trigger]
                if (r, c.t_s) not in failed and c.t_s < lost]
        if r in rest:
            caps += [c for c in vc.captures[vc.next_trigger:] if c.t_s <= t_s]
        done[r] = caps
    return done


def _apply(m: FleetMission, res: ReplanResult) -> None:
    """Swap in the re-planned trajectories and captures (equal to the old ones before the
    splice, so at once) and the new mission end."""
    ts = res.t_splice_s
    for r, traj in res.trajectories.items():
        m.generators[r].trajectory = traj
        vp = m.vplans[r]
        m.vplans[r] = dataclasses.replace(vp, trajectory=traj, captures=[
            c for c in vp.captures if c.t_s <= ts] + list(res.captures[r]))
        vc = m.captures.per_vehicle[r]
        keep = [c for c in vc.captures if c.t_s <= ts]
        vc.captures = keep + sorted(res.captures[r], key=lambda c: c.t_s)
        vc.next_trigger = min(vc.next_trigger, len(keep))
        vc.next_point = min(vc.next_point, len(keep))
    durations = [float(m.generators[r].trajectory.duration_s) for r in _remaining(m)]
    m.duration_s = max(durations) if durations else m.duration_s
    log.info("re-plan applied at t_s %.2f: mission end %.1f s", ts, m.duration_s)


