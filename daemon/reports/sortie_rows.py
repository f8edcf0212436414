"""The report's sortie table (issue 14: "the mission clock and the capture manifest carry across
sorties; the report shows them").

One row per sortie flown, from the ``sortie_done`` events of ``events.jsonl`` (their ``sortie``
figures, fleet.mission.sorties): the sortie, its vehicles, start and end on the mission clock
(the clock runs across sorties, swaps excluded), the captures taken of those planned in it
(manifest numbering goes on across sorties), the battery each vehicle used (reported % at the
sortie's clock start minus at its end) against the model's planned use (energy as a share of the
capacity, climb and landing included), and the swap time after it: wall time (UTC of the events)
from its landing to the next sortie's start (``sortie_start``), "-" after the last one. A
mission without sorties has no rows; a mission that stopped in SWAP shows the swap as "waiting".
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

SORTIE_HEAD = ["sortie", "vehicles", "mission clock start s", "end s", "captures taken / planned",
        "battery used % (planned %)", "swap s"]


def _utc_s(e: dict[str, Any]) -> float | None:
    try:
        return datetime.fromisoformat(str(e.get("utc"))).timestamp()
    except (TypeError, ValueError):
        return None


def _battery(row: dict[str, Any]) -> str:
    start = row.get("battery_pct_start") or {}
    end = row.get("battery_pct_end") or {}
    planned = row.get("battery_planned_pct") or {}
    out = []
    for vid in row.get("vehicles") or sorted(end):
        a, b, p = start.get(vid), end.get(vid), planned.get(vid)
        used = f"{a - b:.0f}" if isinstance(a, int | float) and isinstance(b, int | float) \
            else "?"
        out.append(f"{vid} {used}" + (f" ({p:.0f})" if isinstance(p, int | float) else ""))
    return ", ".join(out) or "-"


def sortie_rows(events: list[dict[str, Any]]) -> list[list[str]]:
    """Header + one row per sortie flown (see the module docstring); [] without sorties."""
    done = [e for e in events if e.get("kind") == "sortie_done"
            and isinstance((e.get("data") or {}).get("sortie"), dict)]
    if not done:
        return []
    starts = {int((e.get("data") or {}).get("sortie", 0)): e for e in events
              if e.get("kind") == "sortie_start"}
    ended = any(e.get("kind") == "mission_ended" for e in events)
    rows = [SORTIE_HEAD]
    for e in done:
        row = e["data"]["sortie"]
        k = int(row.get("sortie", 0))
        nxt = starts.get(k + 1)
        t0, t1 = _utc_s(e), _utc_s(nxt) if nxt is not None else None
        if t0 is not None and t1 is not None:
            swap = f"{t1 - t0:.0f}"
        elif e is done[-1] and not ended and k < int(row.get("sorties", k)):
            swap = "waiting"
        else:
            swap = "-"
        start = row.get("mission_clock_start_s")
        end = row.get("mission_clock_end_s")
        rows.append([
            str(k), ", ".join(row.get("vehicles") or []) or "-",
            f"{start:.1f}" if isinstance(start, int | float) else "-",
            f"{end:.1f}" if isinstance(end, int | float) else "-",
            f"{row.get('captures_taken', '?')} / {row.get('captures_planned', '?')}",
            _battery(row), swap])
    return rows


__all__ = ["SORTIE_HEAD", "sortie_rows"]
