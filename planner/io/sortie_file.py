"""Sorties in the plan file: a mission longer than a battery, flown as several flights.

A plan made with a battery (``planner.battery.capacity_wh``, planner.mission.sorties) carries, next
to
``vehicles`` (the mission as planned, one flight per vehicle: the reference for coverage and the
unsplit figures), a list ``sorties``; the fleet flies those instead, one after the other, with
every vehicle landed and its battery swapped in between::

    "sorties": [{"index": 1, "plan_span_s": [t_from, t_to],
                 "energy_wh": {"uav1": 51.2, ...}, "wait_s": 0.0,
                 "vehicles": [{"id": "uav1", "trajectory": {...}, "captures": [...]}]}]

- ``index`` 1, 2, ... in flying order; ``plan_span_s`` the part of the unsplit mission time the
  sortie flies (its pieces of ``vehicles``' trajectories, shifted);
- each sortie's trajectories have their own time axis from t = 0, start and end at rest at the
  vehicle's start point above its launch point (``launch`` comes from ``vehicles``), and follow
  the same rules as ``vehicles``' (planner.io.planfile validation: contiguity, C2, captures on the
  trajectory); a vehicle with nothing left to fly is absent from a sortie;
- ``energy_wh`` the model's energy of each vehicle's sortie (planner.energy; climb from the
  launch point and landing included); ``wait_s`` how long the vehicles hover at their start
  point before the first leg (the sortie's approach legs are timed to reach the unsplit
  mission together);
- ``replan`` (optional, files without it read as before): the sortie was re-split after a
  vehicle dropped out (planner.mission.sortie_replan): ``{"dropped": "uav2", "after_sortie": 1,
  "appended": false, "tasks": {"uav1": [[u_from, u_to], ...]}}`` (``appended``: a sortie added
  by the re-split, its ``plan_span_s`` the span of the tasks it flies); ``tasks``: the pieces of
  the dropped vehicle's unsplit trajectory (``vehicles``' time) each vehicle flies in it after
  its own part; the plan's
  ``metrics.sortie_replans`` lists the re-plans' figures (added sorties and time, captures
  re-allocated and unreachable).

A file without ``sorties`` (all files before them, and plans made without a battery) reads as one
sortie: ``Plan.sortie_plans()`` returns ``[plan]``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

#: a planner.io.planfile.VehiclePlan (not imported: planner.io.planfile imports this module)
VehiclePlan = Any


@dataclass
class Sortie:
    """One flight of every vehicle in it: index (1-based), the unsplit plan's time span it flies,
    the vehicles' sortie trajectories (own time axis from 0) and their energy (Wh)."""

    index: int
    plan_span_s: tuple[float, float]
    vehicles: list[VehiclePlan]
    energy_wh: dict[str, float] = field(default_factory=dict)
    wait_s: float = 0.0
    #: re-split after a dropout (planner.mission.sortie_replan): ``dropped``, ``after_sortie``,
    #: ``tasks`` {vehicle: [[u_from, u_to], ...]} (the dropped vehicle's unsplit times); None
    replan: dict[str, Any] | None = None

    @property
    def duration_s(self) -> float:
        return max((v.trajectory.duration_s for v in self.vehicles), default=0.0)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "index": int(self.index),
            "plan_span_s": [float(self.plan_span_s[0]), float(self.plan_span_s[1])],
            "energy_wh": {k: float(v) for k, v in self.energy_wh.items()},
            "wait_s": float(self.wait_s),
            "vehicles": [{k: v for k, v in vp.to_dict().items() if k != "launch"}
                         for vp in self.vehicles]}
        if self.replan is not None:
            out["replan"] = self.replan
        return out


def _finite(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ValueError(f"{where}: expected a finite number, got {v!r}")
    return float(v)


def sorties_from_dict(raw: Any, launch: dict[str, list[float]],
                      vehicle_from: Callable[[Any, str], VehiclePlan]) -> list[Sortie]:
    """Validate ``sorties`` (see the module docstring); ``launch``: plan vehicle id -> launch
    point, ``vehicle_from``: planner.io.planfile's vehicle parser. Raises ValueError naming the
    field."""
    if not isinstance(raw, list) or not raw:
        raise ValueError("sorties: expected a non-empty list")
    out: list[Sortie] = []
    for i, s in enumerate(raw):
        w = f"sorties[{i}]"
        if not isinstance(s, dict):
            raise ValueError(f"{w}: expected an object")
        missing = [k for k in ("index", "plan_span_s", "vehicles") if k not in s]
        if missing:
            raise ValueError(f"{w}: missing {', '.join(repr(k) for k in missing)}")
        if s["index"] != i + 1 or isinstance(s["index"], bool):
            raise ValueError(f"{w}.index: expected {i + 1}, got {s['index']!r}")
        span = s["plan_span_s"]
        if not isinstance(span, list) or len(span) != 2:
            raise ValueError(f"{w}.plan_span_s: expected [t_from, t_to]")
        a, b = _finite(span[0], f"{w}.plan_span_s[0]"), _finite(span[1], f"{w}.plan_span_s[1]")
        if b < a:
            raise ValueError(f"{w}.plan_span_s: ends before it starts")
        vs = s["vehicles"]
        if not isinstance(vs, list) or not vs:
            raise ValueError(f"{w}.vehicles: expected a non-empty list")
        vehicles = []
        for j, v in enumerate(vs):
            vw = f"{w}.vehicles[{j}]"
            if not isinstance(v, dict):
                raise ValueError(f"{vw}: expected an object")
            vid = v.get("id")
            if vid not in launch:
                raise ValueError(f"{vw}.id: {vid!r} is not a vehicle of the plan")
            vehicles.append(vehicle_from({**v, "launch": launch[vid]}, vw))
        ids = [v.id for v in vehicles]
        if len(set(ids)) != len(ids):
            raise ValueError(f"{w}.vehicles: duplicate id")
        energy = s.get("energy_wh", {})
        if not isinstance(energy, dict):
            raise ValueError(f"{w}.energy_wh: expected an object")
        e = {str(k): _finite(x, f"{w}.energy_wh.{k}") for k, x in energy.items()}
        rp = s.get("replan")
        if rp is not None and not isinstance(rp, dict):
            raise ValueError(f"{w}.replan: expected an object")
        out.append(Sortie(i + 1, (a, b), vehicles, e,
                          _finite(s.get("wait_s", 0.0), f"{w}.wait_s"), rp))
    return out


__all__ = ["Sortie", "sorties_from_dict"]
