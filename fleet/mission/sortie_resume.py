"""A mission between two sorties survives its ground station (issue 14: SWAP after a crash).

In SWAP every vehicle is disarmed on the ground; what the next sortie needs from the sorties
flown is small: which sortie comes next, the mission clock so far, the capture manifest (its
numbering goes on) and the sortie figures. ``save_swap`` writes it atomically to
``sorties.json`` in the mission directory when the fleet enters SWAP (fleet.mission.sorties._swap)::

    {"schema": "reconfleet.sorties/1", "next_sortie": 2, "sorties": 3,
     "mission_clock_s": 812.4, "captures_recorded": 412, "figures": [{...sortie 1...}],
     "replans": [], "plan_file": null}

(``replans``: the re-splits after a dropout, fleet.mission.sortie_dropout, whose plan file
``plan_file`` (``plan_resplit.json``) holds the sorties flown next; older records have neither.)

A ground station restarted after a crash (the daemon: daemon.service.swap_recovery) makes a
fresh FleetMission of the same plan, then ``resume_in_swap`` with that record and the manifest
(``captures.json``, kept by fleet.mission.records.MissionRecorder.reopen): the sorties flown are
marked done (their captures counted as triggered, taken as the manifest says), the mission clock
and the manifest numbering continue, and the mission starts in phase SWAP: ``connect()`` as
always, ``preflight()`` only moves to SWAP (the preflight runs on ``resume``, as after any
swap), ``run()`` waits there for ``resume`` (``land`` / ``abort`` end it) and flies the next
sortie (fleet.mission.sequence._fly_sequence).
"""

from __future__ import annotations

import asyncio
import json
import logging
from pathlib import Path
from typing import Any

from fleet.errors import FleetError
from fleet.mission.records import _dumps
from planner import atomic

#: a fleet.mission.core.MissionCore (not imported: it imports fleet.mission.sorties, which
#: imports this module, and the import graph has no circles, tests/test_import_graph.py)
MissionCore = Any

log = logging.getLogger(__name__)
_SORTIES_FILE = "sorties.json"
_SCHEMA = "reconfleet.sorties/1"
_TAKEN = ("ok", "virtual")


def _swap_record(m: MissionCore) -> dict[str, Any]:
    """What ``sorties.json`` holds in SWAP (see the module docstring)."""
    s = m.sorties
    return {"schema": _SCHEMA, "next_sortie": s.index + 2, "sorties": s.n,
            "mission_clock_s": round(s.offset_s + m.clock.mission_time_s, 3),
            "captures_recorded": len(m.captures.manifest), "figures": list(s.figures),
            "replans": list(s.replans),
            "plan_file": "plan_resplit.json" if s.replans else None}


async def _save_swap(m: MissionCore) -> None:
    """Write ``sorties.json`` (atomic, off the event loop) when the mission records; a write
    failure is an event, never a failed mission (the vehicles are on the ground)."""
    if m.recorder is None:
        return
    path = Path(m.recorder.dir) / _SORTIES_FILE
    try:
        await asyncio.to_thread(atomic.write_text, path, _dumps(_swap_record(m)))
    except OSError as err:
        m.emit("swap_not_saved", f"cannot write {path.name}: {err}; a ground station "
               "restarted now cannot fly the next sortie", level=logging.ERROR)


def read_swap(mission_dir: str | Path) -> dict[str, Any]:
    """``sorties.json`` of a mission directory; FleetError naming the problem."""
    path = Path(mission_dir) / _SORTIES_FILE
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise FleetError(f"{path.name}: {err}") from err
    if not isinstance(rec, dict) or rec.get("schema") != _SCHEMA:
        raise FleetError(f"{path.name}: not a {_SCHEMA} record")
    for key in ("next_sortie", "sorties", "mission_clock_s"):
        if isinstance(rec.get(key), bool) or not isinstance(rec.get(key), int | float):
            raise FleetError(f"{path.name}: {key} missing or not a number")
    return rec


def resume_in_swap(m: MissionCore, rec: dict[str, Any], manifest: list[dict[str, Any]]
                   ) -> None:
    """Make the fresh mission ``m`` (not connected yet) continue in SWAP before sortie
    ``rec['next_sortie']`` (see the module docstring). FleetError when the record does not fit
    the plan."""
    s = m.sorties
    nxt = int(rec["next_sortie"]) - 1  # 0-based
    if rec.get("replans") and int(rec["sorties"]) != s.n:
        raise FleetError(f"{_SORTIES_FILE}: the sorties were re-split after a dropout: continue "
                         f"with the plan file {rec.get('plan_file')} of the mission directory")
    if int(rec["sorties"]) != s.n or not 1 <= nxt < s.n:
        raise FleetError(f"{_SORTIES_FILE}: sortie {nxt + 1} of {rec['sorties']} does not fit "
                         f"the plan's {s.n} sorties")
    s.index = nxt - 1  # the sortie flown last
    s.offset_s = float(rec["mission_clock_s"])
    s.figures = [dict(f) for f in rec.get("figures") or [] if isinstance(f, dict)]
    flown = s.plans[:nxt]
    for vid, vc in m.captures.per_vehicle.items():
        vc.captures = [c for p in flown for v in p.vehicles if v.id == vid
                       for c in sorted(v.captures, key=lambda c: c.t_s)]
        vc.next_trigger = vc.next_point = len(vc.captures)
        rows = [r for r in manifest if r.get("vehicle") == vid]
        vc.taken = sum(1 for r in rows if r.get("camera_result") in _TAKEN)
        vc.failed = len(rows) - vc.taken
    m.captures.manifest = [dict(r) for r in manifest]
    m.captures.set_next_index(len(manifest))
    m.captures.time_offset_s = s.offset_s
    s.resumed_in_swap = True
    log.info("resuming in SWAP before sortie %d of %d at mission clock %.1f s (%d captures "
             "recorded)", nxt + 1, s.n, s.offset_s, len(manifest))


__all__ = ["read_swap", "resume_in_swap"]
