"""Missions longer than a battery: split a validated plan into sorties (issue 14, part 1).

``split_plan(plan, params, checker, z_safe_m)`` cuts the unsplit mission (one flight per
vehicle, planner.mission.outer_loop) at common mission times c_1 < c_2 < ... (every vehicle's
sortie k
flies the unsplit mission from c_{k-1} to c_k), so that within a sortie the vehicles keep the
relative timing the unsplit plan was separated with. Each sortie is a flight of its own, on its
own time axis from t = 0, starting and ending at rest at the vehicle's start point above its
launch point:

- sortie k > 1 begins with an **approach leg** from the start point (at rest) to the unsplit
  trajectory's state (position, velocity, acceleration: C2) at c_{k-1}: directly, else climbing
  over the start point first, else up to the safe altitude above the scene, across and down;
  the vehicles whose approach is shorter hover at their start point first (``wait``), so that
  every vehicle joins the unsplit mission at the same sortie time;
- sortie k < last ends with a **return leg** from the state at c_k to rest at the start point
  (same three routes, reversed), planned for every vehicle at the same sortie time;
- every leg and hover is checked like the planner's own (planner.search.kernels.SafetyChecker:
  clearance from the mesh, the planned separation from the other vehicles' sortie trajectories
  at the same times, and their launch columns); the pieces of the unsplit plan keep its
  separation because they are all shifted by the same time. The caller validates every sortie
  as a plan of its own (planner.yardstick.evaluate.check_plan);
- energy (planner.energy's power model, EnergyParams): a sortie's trajectory plus the climb
  from the launch point to the start point (``takeoff_mps``) and the descent to land
  (``land_mps``) must fit ``BatteryParams.usable_wh`` (capacity minus ``reserve_pct``). c_k is
  the latest time on a ``cut_step_s`` grid whose estimated return still fits; when the planned
  legs do not fit or are not safe, c_k moves earlier (10 % of the sortie, at least one step).

A sortie ends only where every vehicle still has unsplit mission left (at least
``_MIN_TAIL_S``, or a quarter of the shortest mission): every vehicle flies every sortie.
PlanningError when a sortie cannot make progress (battery too small for the legs) or the
durations are too unbalanced for that rule.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from planner.arrays import FloatArray
from planner.energy import EnergyParams, trajectory_energy_wh
from planner.errors import PlanningError
from planner.io.planfile import Capture, Plan, VehiclePlan
from planner.io.sortie_file import Sortie
from planner.mission.sortie_legs import (
    SortieContext,
    _Build,
    _check,
    _cumulative_wh,
    _hover3,
    _options,
    ground_wh,
    slice_segments,
)
from planner.params import BatteryParams, PlannerParams
from planner.search.kernels import Keepout, Timeline

log = logging.getLogger(__name__)

_MIN_TAIL_S = 20.0  # unsplit mission left to every vehicle after a cut
_MAX_TRIES = 25
_WAIT_STEP_S = 10.0


@dataclass
class _Vehicle:
    vp: VehiclePlan
    start: FloatArray
    keepout: Keepout
    t: FloatArray  # energy grid
    cum: FloatArray

    @property
    def duration_s(self) -> float:
        return float(self.vp.trajectory.duration_s)

    def wh_between(self, a: float, b: float) -> float:
        return float(np.interp(b, self.t, self.cum) - np.interp(a, self.t, self.cum))


def _approaches(vs: list[_Vehicle], c: float, ctx: SortieContext
                ) -> tuple[list[_Build], float]:
    """Hover + approach legs of every vehicle to its unsplit state at c, timed to end together
    (at the returned sortie time W); checked against each other and the shifted pieces."""
    cands = []
    for v in vs:
        st = v.vp.trajectory.state_at(c)
        z = np.zeros(3)
        opts = _options(v.start, z, z, st.pos_enu, st.vel_enu, st.acc_enu, ctx, rising=True)
        if not opts:
            raise PlanningError(f"no feasible approach leg to t = {c:.0f} s", vehicle_id=v.vp.id)
        cands.append(opts)
    w = math.ceil(max(sum(x[0] for x in o[0]) for o in cands) * 10) / 10
    bad = 0
    for _ in range(12):
        builds: list[_Build | None] = [None] * len(vs)

        def timeline(j: int, w: float = w, builds: list[_Build | None] = builds) -> Timeline:
            b = builds[j]
            if b is None:  # not planned yet: hovers at its start, then its piece
                b = _Build()
                b.add_xyz(w, _hover3(vs[j].start), 0.0)
                for T, co in zip(*slice_segments(vs[j].vp.trajectory, c, c + 600.0),
                                 strict=True):
                    b.add(T, co)
            return b.timeline()

        for i, v in enumerate(vs):
            others = [timeline(j) for j in range(len(vs)) if j != i]
            kos = [o.keepout for j, o in enumerate(vs) if j != i]
            yaw = float(v.vp.trajectory.yaw(c))
            for legs in cands[i]:
                dur = sum(x[0] for x in legs)
                if dur > w + 1e-9:
                    continue
                wait = w - dur
                full = ([(wait, _hover3(v.start))] if wait > 1e-6 else []) + legs
                if _check(ctx, full, 0.0, others, kos):
                    b = _Build()
                    for T, co in full:
                        b.add_xyz(T, co, yaw)
                    builds[i] = b
                    break
            if builds[i] is None:
                bad = i
                break
        if all(b is not None for b in builds):
            return [b for b in builds if b is not None], w
        # the blocked vehicle's next longer option (a route over the scene), else wait longer
        longer = [sum(x[0] for x in o) for o in cands[bad]]
        longer = [d for d in longer if d > w + 1e-9]
        log.debug("%s: no safe approach to t = %.0f s within %.1f s", vs[bad].vp.id, c, w)
        w = math.ceil(min(longer) * 10) / 10 if longer else w + _WAIT_STEP_S
    raise PlanningError(f"no separated approach legs to the mission at t = {c:.0f} s",
                        vehicle_id=vs[bad].vp.id)


def _returns(vs: list[_Vehicle], builds: list[_Build], ctx: SortieContext) -> bool:
    """Append every vehicle's return leg (in place); False when one has no safe route."""
    for i, v in enumerate(vs):
        b = builds[i]
        traj = b.trajectory()
        st = traj.end_state()
        if float(np.linalg.norm(st.pos_enu - v.start)) < 1e-3 and float(
                np.linalg.norm(st.vel_enu)) < 1e-6:
            continue
        others = [o.timeline() for j, o in enumerate(builds) if j != i]
        kos = [o.keepout for j, o in enumerate(vs) if j != i]
        yaw = float(traj.yaw(traj.duration_s))
        z = np.zeros(3)
        for legs in _options(st.pos_enu, st.vel_enu, st.acc_enu, v.start, z, z, ctx,
                             rising=False):
            if _check(ctx, legs, b.t_end, others, kos):
                for T, co in legs:
                    b.add_xyz(T, co, yaw)
                break
        else:
            log.debug("%s: no safe return leg from t %.0f", v.vp.id, b.t_end)
            return False
    return True


def _sortie(vs: list[_Vehicle], c: float, c2: float, ctx: SortieContext,
            app: tuple[list[_Build], float] | None) -> tuple[list[_Build], float] | None:
    """Every vehicle's sortie from c to c2 (after the approaches ``app``, None for the first
    sortie; a return unless c2 is the end), or None when the returns are not safe."""
    if app is None:
        builds, w = [_Build() for _ in vs], 0.0
    else:
        builds, w = [b.copy() for b in app[0]], app[1]
    for v, b in zip(vs, builds, strict=True):
        for T, co in zip(*slice_segments(v.vp.trajectory, c, c2), strict=True):
            b.add(T, co)
    if c2 < max(v.duration_s for v in vs) - 1e-9 and not _returns(vs, builds, ctx):
        return None
    return builds, w


def _return_estimate_wh(p: FloatArray, home: FloatArray, ctx: SortieContext) -> float:
    lim = ctx.params.limits
    dxy = float(np.linalg.norm(p[:2] - home[:2]))
    dz = float(p[2] - home[2])
    t = dxy / (0.6 * lim.v_xy_mps) + max(dz, 0.0) / (0.8 * lim.v_down_mps) + max(
        -dz, 0.0) / (0.8 * lim.v_up_mps) + 8.0
    return 1.15 * ctx.energy.hover_power_w() * t / 3600.0


def split_plan(plan: Plan, params: PlannerParams, ctx: SortieContext) -> Plan:
    """The plan with ``sorties`` (see the module docstring); the plan itself when no battery is
    configured or when every vehicle's flight fits one battery (``metrics['sorties']`` then
    records the single sortie's figures). Raises PlanningError."""
    bp, ep = params.battery, ctx.energy
    if bp.capacity_wh is None:
        return plan
    usable = bp.usable_wh
    vs = []
    for vp in plan.vehicles:
        start = vp.trajectory.position(0.0)
        t, cum = _cumulative_wh(vp.trajectory, ep)
        vs.append(_Vehicle(vp, start, Keepout.launch_column(np.asarray(vp.launch_enu), start),
                           t, cum))
    ground = {v.vp.id: ground_wh(float(v.start[2] - v.vp.launch_enu[2]), bp, ep) for v in vs}
    end = max(v.duration_s for v in vs)
    unsplit = {v.vp.id: ground[v.vp.id] + v.wh_between(0.0, v.duration_s) for v in vs}
    if max(unsplit.values()) <= usable:
        plan.metrics["sorties"] = _figures(plan, [], unsplit, bp, ep, usable)
        return plan
    shortest = min(v.duration_s for v in vs)
    last_cut = shortest - min(_MIN_TAIL_S, 0.25 * shortest)
    sorties: list[Sortie] = []
    c = 0.0
    while c < end - 1e-9:
        k = len(sorties) + 1
        lead: dict[str, float] = {v.vp.id: 0.0 for v in vs}
        app = None
        if k > 1:  # the approach energy at c is known before the cut is chosen
            app = _approaches(vs, c, ctx)
            lead = {v.vp.id: trajectory_energy_wh(b.trajectory(), ep) for v, b in
                    zip(vs, app[0], strict=True)}

        def fits(t: float, lead: dict[str, float] = lead, c: float = c) -> bool:
            for v in vs:
                e = ground[v.vp.id] + lead[v.vp.id] + v.wh_between(c, min(t, v.duration_s))
                if t < v.duration_s:
                    e += _return_estimate_wh(v.vp.trajectory.position(t), v.start, ctx)
                if e > usable:
                    return False
            return True

        # the latest grid time (<= last_cut, or the end) whose estimate fits: the return
        # estimate is not monotone in t (the mission passes near the start point again)
        grid = [t for t in np.arange(c + bp.cut_step_s, end, bp.cut_step_s) if t <= last_cut]
        # (none: the planned legs decide, from the first grid time on)
        c2 = next((float(t) for t in [end, *grid[::-1]] if fits(float(t))),
                  min(c + bp.cut_step_s, end))
        def attempt(t: float, app: Any = app, c: float = c, k: int = k
                    ) -> tuple[list[_Build], float, dict[str, float]] | None:
            got = _sortie(vs, c, t, ctx, app)
            if got is None:
                return None
            wh = {v.vp.id: ground[v.vp.id] + trajectory_energy_wh(b.trajectory(), ep)
                  for v, b in zip(vs, got[0], strict=True)}
            if max(wh.values()) > usable:
                log.debug("sortie %d to t %.0f needs %.1f Wh > %.1f", k, t, max(wh.values()),
                          usable)
                return None
            return got[0], got[1], wh

        best = None
        for _ in range(_MAX_TRIES):  # earlier until the planned sortie fits
            if c2 <= c + bp.cut_step_s - 1e-9:
                raise PlanningError(
                    f"sortie {k} cannot fly any of the mission after t = {c:.0f} s within the "
                    f"usable battery ({usable:.1f} Wh): the battery is too small for the legs "
                    "to and from the mission, or the vehicles' mission times too unbalanced")
            best = attempt(c2)
            if best is not None:
                break
            c2 = c + math.floor((c2 - c - max(bp.cut_step_s, 0.1 * (c2 - c))) / bp.cut_step_s
                                ) * bp.cut_step_s
        if best is None:
            raise PlanningError(f"sortie {k}: no cut after t = {c:.0f} s fits the battery")
        for _ in range(_MAX_TRIES):  # later while it still fits (the estimate is cautious)
            nxt = min(c2 + bp.cut_step_s, end)
            if c2 >= end or (nxt < end and nxt > last_cut):
                break
            got = attempt(nxt)
            if got is None:
                break
            c2, best = nxt, got
        builds, w, wh = best
        vehicles = []
        for v, b in zip(vs, builds, strict=True):
            last = c2 >= end - 1e-9
            caps = [Capture(w + cp.t_s - c, np.asarray(cp.pos_enu).copy(), cp.yaw_rad,
                            cp.gimbal_pitch_rad) for cp in v.vp.captures
                    if c - 1e-9 <= cp.t_s and (cp.t_s < c2 - 1e-9 or last)]
            vehicles.append(VehiclePlan(v.vp.id, np.asarray(v.vp.launch_enu).copy(),
                                        b.trajectory(), caps))
        sorties.append(Sortie(k, (c, c2), vehicles, wh, w))
        log.info("sortie %d: mission %.0f-%.0f s, %.0f s, max %.1f Wh of %.1f", k, c, c2,
                 sorties[-1].duration_s, max(wh.values()), usable)
        c = c2
    out = replace(plan, sorties=sorties, metrics=dict(plan.metrics))
    out.metrics["sorties"] = _figures(plan, sorties, unsplit, bp, ep, usable)
    return out


def _figures(plan: Plan, sorties: list[Sortie], unsplit: dict[str, float], bp: BatteryParams,
             ep: EnergyParams, usable: float) -> dict[str, Any]:
    """Plan metrics: number of sorties, their durations and energies, the total mission time
    with take-offs, landings and swaps (``swap_s``), the unsplit energy."""
    h = max(float(v.trajectory.position(0.0)[2] - v.launch_enu[2]) for v in plan.vehicles)
    ground_s = h / bp.takeoff_mps + h / bp.land_mps
    durs = [s.duration_s for s in sorties] or [plan.max_time_s]
    return {"n": max(1, len(sorties)), "usable_wh": usable, "capacity_wh": bp.capacity_wh,
            "duration_s": durs,
            "energy_wh_max": [max(s.energy_wh.values()) for s in sorties]
            or [max(unsplit.values())],
            "unsplit_energy_wh_max": max(unsplit.values()),
            "total_time_s": sum(durs) + len(durs) * ground_s + (len(durs) - 1) * bp.swap_s,
            "hover_power_w": ep.hover_power_w()}


def sortie_energy_check(plan: Plan, bp: BatteryParams, ep: EnergyParams | None = None
                        ) -> list[str]:
    """Reasons a plan's sorties (the plan itself when it has none) do not fit the battery
    ``bp`` (usable capacity, climb and landing included); empty when they fit or no battery is
    configured."""
    if bp.capacity_wh is None:
        return []
    ep = ep or EnergyParams()
    out = []
    for k, sp in enumerate(plan.sortie_plans(), 1):
        for v in sp.vehicles:
            h = float(v.trajectory.position(0.0)[2] - v.launch_enu[2])
            wh = ground_wh(h, bp, ep) + trajectory_energy_wh(v.trajectory, ep)
            if wh > bp.usable_wh + 1e-6:
                what = f"sortie {k}" if plan.sorties else "the plan (no sorties)"
                out.append(f"{v.id}: {what} needs {wh:.1f} Wh, more than the usable battery "
                           f"{bp.usable_wh:.1f} Wh ({bp.capacity_wh:g} Wh - {bp.reserve_pct:g} "
                           "% reserve): re-plan with --battery")
    return out


_SAFE_ALT_MARGIN_M = 3.0  # the legs' safe transit altitude above the scene's top and d_clear


def prepared_context(prep: Any, params: PlannerParams, energy: EnergyParams | None = None
                     ) -> SortieContext:
    """The sortie legs' context from the planner's preparation (planner.mission.prep.Prepared):
    its safety checker, the safe altitude above the scene."""
    z_safe = float(prep.scene.top_z_m) + params.safety.d_clear_m + _SAFE_ALT_MARGIN_M
    return SortieContext(prep.search.safety, z_safe, params, energy or EnergyParams())


def split_prepared(plan: Plan, params: PlannerParams, prep: Any,
                   energy: EnergyParams | None = None) -> Plan:
    """``split_plan`` with the planner's preparation (planner.mission.prep.Prepared: its safety
    checker, scene and clearance field), then every sortie validated as a plan of its own
    (planner.yardstick.evaluate.check_plan); PlanningError on any problem."""
    from planner.yardstick.evaluate import check_plan

    if params.battery.capacity_wh is None:
        return plan
    out = split_plan(plan, params, prepared_context(prep, params, energy))
    problems = []
    for k, sp in enumerate(out.sortie_plans() if out.sorties else [], 1):
        problems += [f"sortie {k}: {r}" for r in check_plan(
            sp, params, prep.space.clearance_m, prep.space.error_bound_m)]
    if problems:
        raise PlanningError("the planned sorties are invalid: " + "; ".join(problems))
    return out

__all__ = ["prepared_context", "sortie_energy_check", "split_plan", "split_prepared"]
