"""Is this plan flyable under the safety numbers in force? The check before anything arms.

``check_flyable(plan, safety, limits, ...)`` is the planner half of the one gate that every path
flying a plan goes through before it connects to or arms a vehicle (``fleet.safety.plan_gate``,
called
by ``reconfleet fly`` and the daemon's ``start``). ``safety`` and ``limits`` are those of the
config in force (the only source of the safety numbers: the plan's own recorded numbers are
checked against them, never used instead). It refuses, with every reason:

1. a plan planned with a smaller d_safe or d_clear than the config's (``params.safety``, or for
   older files ``params.derived``): its separation was planned for a weaker rule;
2. a plan marked incomplete (``Plan.completion_status``: stopped short of its coverage target)
   unless ``accept_incomplete`` (the operator's explicit ``--accept-incomplete`` /
   ``{"accept_incomplete": true}``);
3. everything ``planner.yardstick.evaluate.check_plan`` checks, with the config's d_safe, d_clear
and
   limits: every pair of vehicles >= d_safe over the whole mission (exact,
   planner.mission.separation),
   no vehicle within d_safe of another's launch column, the vehicle limits, start and end at
   rest above the launch point, captures on the trajectory (segment continuity was checked when
   the file was read: planner.io.planfile), no two captures of one vehicle closer in time than
   the camera's interval (the larger of the plan's recorded ``search.min_capture_interval_s`` and
   ``min_capture_interval_s``, the config's, when given: a plan cannot lower it for itself);
4. launch points farther than ``launch_tolerance_m`` from the configured ones (when given);
5. a plan with sorties (planner.io.sortie_file): items 3 and 4 for every sortie as a flight of its
   own; with a battery configured (``battery``: the config's ``planner.battery``), every
   sortie's (or the unsplit plan's) model energy within the usable capacity
   (planner.mission.sorties.sortie_energy_check);
6. where the scene is at hand (a built-in scene, or the plan's mesh file exists): the scene's
   sha256 against the plan's, and the clearance from the mesh >= d_clear. A scene not at hand
   (a synthetic plan, a mesh file not on this machine) is reported in ``notes``: its clearance
   and hash are not checked.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from planner.arrays import FloatArray
from planner.errors import PlannerError
from planner.io.planfile import Completion, Plan
from planner.params import BatteryParams, PlannerParams, SafetyParams, VehicleLimits

log = logging.getLogger(__name__)



class PlanNotFlyable(PlannerError):
    """The plan must not be flown under the config in force; ``reasons`` lists every problem."""

    def __init__(self, reasons: list[str], where: str = "the plan") -> None:
        super().__init__(f"{where} is not flyable: " + "; ".join(reasons))
        self.reasons = list(reasons)


@dataclass
class FlyCheck:
    """The verdict. reasons: why the plan is refused (empty: flyable); notes: what was not
    checked or was accepted; checked: what was checked; completion: the plan's record."""

    reasons: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    checked: list[str] = field(default_factory=list)
    completion: Completion | None = None

    @property
    def ok(self) -> bool:
        return not self.reasons

    def raise_if_refused(self, where: str = "the plan") -> None:
        if self.reasons:
            raise PlanNotFlyable(self.reasons, where)

    def to_dict(self) -> dict[str, Any]:
        return {"ok": self.ok, "reasons": list(self.reasons), "notes": list(self.notes),
                "checked": list(self.checked),
                "completion": None if self.completion is None else self.completion.to_dict()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FlyCheck:
        c = d.get("completion")
        return cls(list(d.get("reasons", [])), list(d.get("notes", [])),
                   list(d.get("checked", [])), None if c is None else Completion(**c))


def planned_safety(plan: Plan) -> dict[str, float]:
    """The d_safe_m / d_clear_m the plan was planned with, where it records them."""
    out: dict[str, float] = {}
    params = plan.params if isinstance(plan.params, dict) else {}
    for src in (params.get("derived"), params.get("safety")):  # safety wins over derived
        if isinstance(src, dict):
            for k in ("d_safe_m", "d_clear_m"):
                v = src.get(k)
                if isinstance(v, int | float) and not isinstance(v, bool):
                    out[k] = float(v)
    return out


def _scene_at_hand(plan: Plan) -> str | None:
    """None when the plan's scene can be rebuilt here, else why not."""
    from planner.scene.builtin import SCENE_NAMES

    if plan.scene_path:
        return None if Path(plan.scene_path).is_file() else \
            f"mesh file not found (looked at {', '.join(plan.scene_looked or (plan.scene_path,))})"
    if plan.scene_name in SCENE_NAMES:
        return None
    return f"scene {plan.scene_name or '(unnamed)'!r} is neither a built-in scene nor a mesh file"


def check_flyable(plan: Plan, safety: SafetyParams, limits: VehicleLimits, *,
                  accept_incomplete: bool = False,
                  launch_enu_m: dict[str, FloatArray | None] | None = None,
                  launch_tolerance_m: float | None = None,
                  use_scene: bool = True,
                  battery: BatteryParams | None = None,
                  min_capture_interval_s: float | None = None) -> FlyCheck:
    """The verdict on ``plan`` under ``safety`` and ``limits`` (see the module docstring).

    launch_enu_m: plan vehicle id -> the configured launch point (3,) ENU m or None (not
    configured); launch_tolerance_m: how far the plan's may be from it. use_scene False skips
    the scene (hash, clearance) even when at hand. Never raises for a bad plan: every problem
    is a reason.
    """
    out = FlyCheck()
    planned = planned_safety(plan)
    for key, mine in (("d_safe_m", safety.d_safe_m), ("d_clear_m", safety.d_clear_m)):
        if key in planned and planned[key] < mine - 1e-9:
            out.reasons.append(f"the plan was planned with {key} = {planned[key]:g} m, below "
                               f"the config's {mine:g} m (re-plan with the config in force)")
    out.checked.append("planned safety numbers")
    out.completion = plan.completion_status()
    if out.completion is None:
        out.notes.append("the plan has no completion record (older file)")
    elif not out.completion.complete:
        if accept_incomplete:
            out.notes.append(f"accepted by the operator: {out.completion.describe()}")
        else:
            out.reasons.append(f"the plan is {out.completion.describe()}; fly it only with "
                               "--accept-incomplete / {\"accept_incomplete\": true}")
    out.checked.append("completion")
    try:
        base = plan.planner_params()
    except PlannerError as err:
        out.reasons.append(str(err))
        return out
    interval_s = base.search.min_capture_interval_s
    if min_capture_interval_s is not None:
        interval_s = max(interval_s, float(min_capture_interval_s))
    params = base.model_copy(update={
        "safety": safety, "limits": limits,
        "search": base.search.model_copy(update={"min_capture_interval_s": interval_s})})
    clearance_fn, error_bound = _clearance(plan, base, out) if use_scene else (None, 0.0)
    if not use_scene:
        out.notes.append("scene not checked (clearance, sha256)")
    from planner.yardstick.evaluate import check_plan

    flights = plan.sortie_plans()
    for k, flight in enumerate(flights, 1):
        where = f"sortie {k} of {len(flights)}: " if plan.sorties else ""
        out.reasons += [where + r for r in check_plan(flight, params, clearance_fn,
                                                      error_bound)]
    out.checked.append("separation, launch columns, limits, rest at start and end, captures, "
                       "capture interval"
                       + (f" (each of {len(flights)} sorties)" if plan.sorties else ""))
    if battery is not None and battery.capacity_wh is not None:
        from planner.mission.sorties import sortie_energy_check

        out.reasons += sortie_energy_check(plan, battery)
        out.checked.append(f"energy within the usable battery ({battery.usable_wh:.1f} Wh)")
    if launch_enu_m:
        tol = 0.0 if launch_tolerance_m is None else float(launch_tolerance_m)
        for v in plan.vehicles:
            want = launch_enu_m.get(v.id)
            if want is None:
                continue
            d = float(np.linalg.norm(np.asarray(v.launch_enu, dtype=np.float64)
                                     - np.asarray(want, dtype=np.float64)))
            if d > tol:
                out.reasons.append(f"{v.id}: the plan's launch point is {d:.2f} m from the "
                                   f"configured one (tolerance {tol:g} m)")
        out.checked.append("launch points against the config")
    return out


def _clearance(plan: Plan, params: PlannerParams, out: FlyCheck) -> tuple[Any, float]:
    """The scene's clearance field (and its error bound) when the scene is at hand; records
    the scene check in ``out``."""
    why = _scene_at_hand(plan)
    if why is not None:
        out.notes.append(f"{why}: clearance from the mesh and the scene sha256 not checked")
        return None, 0.0
    from planner.mission.prep import safe_space
    from planner.yardstick.evaluate import scene_of_plan

    try:
        scene = scene_of_plan(plan, params)  # checks the sha256
        space = safe_space(scene, params)
    except PlannerError as err:
        out.reasons.append(f"scene: {err}")
        return None, 0.0
    out.checked.append("scene sha256, clearance from the mesh")
    return space.clearance_m, float(space.error_bound_m)
