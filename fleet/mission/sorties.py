"""Flying a plan with sorties (planner.mission.sorties): one flight per battery, a SWAP on the
ground
between them, and the live battery against the energy model.

A FleetMission of a plan with sorties (``Plan.sortie_plans()``; a plan without them is one
sortie and nothing here changes its flight) flies sortie 1 as any plan, lands every vehicle, and
ends the flight in phase ``swap`` instead of ``landed``: every vehicle disarmed on the ground, a
``swap`` event naming the next sortie and the battery it needs. There the operator swaps
batteries and SD cards and sends ``resume`` (the daemon's ``cmd/resume``, ``reconfleet fly``'s
``r`` key / control socket); ``land`` or ``abort`` end the mission there (phase ``landed`` /
``aborted``). On ``resume`` the preflight runs again (fleet.safety.preflight) and every vehicle's
battery must be above the next sortie's need (its planned energy as a share of the plan's
battery capacity, plus the reserve); a failure is an event and the mission stays in SWAP. Then
the next sortie is loaded (trajectories, captures, duration) and flown from take-off.

Carried across sorties: the mission clock (``SortieRun.offset_s``: every event's and capture's
mission time counts from the start of sortie 1, swaps excluded), the capture manifest (one
numbering; captures of every sortie accumulate in the scheduler) and the tracking figures.
``SortieRun.figures`` has one row per sortie flown (duration, captures planned/taken, battery
at the end) for the summary.

Live battery (``fleet.mission.battery_return._check_battery``, from the safety monitor loop):
the planned battery at sortie time tau is ``100 - 100 (E_climb + E(0..tau)) / capacity``
(planner.energy's model, the plan's ``planner.battery``); a vehicle whose reported battery is
more than ``live_margin_pct`` below it (its reserve is then still untouched: the margin is
smaller than the reserve) flies its own planned, separated return now while the others fly on
(fleet.mission.battery_return), once per sortie per vehicle. In a mission with sorties its
captures of that sortie are not flown; with the next sortie (``_load``: a new battery) it is
part of the mission again.
"""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from fleet.errors import FleetError
from fleet.mission.sortie_dropout import _BATTERY_RETURN_REASON as BATTERY_RETURN_REASON
from fleet.mission.sortie_dropout import _flying, _pending, _resplit
from fleet.mission.sortie_resume import _save_swap
from planner.energy import EnergyParams, power_w
from planner.params import BatteryParams

if TYPE_CHECKING:
    from planner.io import Plan

#: a fleet.mission.fleet_mission.FleetMission (not imported: fleet.mission.fleet_mission imports
# this module, and the import
#: graph has no circles, tests/test_import_graph.py)
FleetMission = Any

log = logging.getLogger(__name__)


class _SortieRun:
    """The sorties of one FleetMission: plans in order, the current one, the figures."""

    def __init__(self, plan: Plan) -> None:
        self.plans: list[Plan] = plan.sortie_plans()
        self.meta = plan.sorties or []
        raw = plan.params.get("battery")
        try:
            self.battery = BatteryParams.model_validate(raw or {})
        except ValueError:
            self.battery = BatteryParams()
        self.energy = EnergyParams()
        self.index = 0  # 0-based
        self.offset_s = 0.0
        self.figures: list[dict[str, Any]] = []
        self.battery_returned: set[str] = set()  # fleet.mission.battery_return
        #: sortie index -> vehicle -> reported battery % when its mission clock started
        self.battery_start_pct: dict[int, dict[str, float]] = {}
        #: continued in SWAP after a ground-station restart (fleet.mission.sortie_resume)
        self.resumed_in_swap = False
        # after a dropout (fleet.mission.sortie_dropout): the plan the sorties come from (the
        # re-split one once re-planned), where each dropped vehicle left the unsplit mission,
        # the vehicles re-split for, the re-plans' figures
        self.source_plan: Plan = plan
        self.drop_from_s: dict[str, float] = {}
        self.resplit_done: set[str] = set()
        self.replans: list[dict[str, Any]] = []
        self._curves: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    @property
    def has_sorties(self) -> bool:
        """The plan is split into sorties (its ``sorties`` metadata, the re-split one after a
        dropout): a dropped vehicle's work is re-split in SWAP (fleet.mission.sortie_dropout),
        not re-planned in flight (fleet.mission.dropout). The one test of it."""
        return bool(self.meta)

    @property
    def n(self) -> int:
        return len(self.plans)

    @property
    def current(self) -> Plan:
        return self.plans[self.index]

    def captures_not_loaded(self) -> int:
        """Captures of the sorties after the current one (not flown: a mission ended early)."""
        return sum(len(v.captures) for p in self.plans[self.index + 1:] for v in p.vehicles)

    def has_next(self) -> bool:
        return self.index + 1 < self.n

    def need_pct(self, index: int, vid: str) -> float | None:
        """Battery % vehicle vid needs to start sortie ``index`` (0-based): its planned energy
        as a share of the capacity plus the reserve; None without a capacity."""
        cap = self.battery.capacity_wh
        if cap is None:
            return None
        wh = None
        if index < len(self.meta):
            wh = self.meta[index].energy_wh.get(vid)
        if wh is None:
            _, cum = self.curve(vid, index)
            wh = float(cum[-1]) if len(cum) else 0.0
        return min(100.0, 100.0 * wh / cap + self.battery.reserve_pct)

    def curve(self, vid: str, index: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(t_s, Wh used since the ground) along vehicle vid's sortie (climb included)."""
        index = self.index if index is None else index
        key = f"{index}:{vid}"
        if key not in self._curves:
            vp = self.plans[index].vehicle(vid)
            traj = vp.trajectory
            n = max(2, math.ceil(traj.duration_s / 0.5) + 1)
            t = np.linspace(0.0, traj.duration_s, n)
            pw = power_w(traj.derivative(t, 1), traj.derivative(t, 2), self.energy)
            cum = np.concatenate([[0.0], np.cumsum((pw[1:] + pw[:-1]) / 2 * np.diff(t))])
            h = float(traj.position(0.0)[2] - np.asarray(vp.launch_enu)[2])
            bp = self.battery
            up = float(power_w([[0, 0, bp.takeoff_mps]], [[0, 0, 0]], self.energy)[0])
            self._curves[key] = (t, cum / 3600.0 + up * h / bp.takeoff_mps / 3600.0)
        return self._curves[key]

    def planned_pct(self, vid: str, tau_s: float) -> float | None:
        cap = self.battery.capacity_wh
        if cap is None:
            return None
        t, wh = self.curve(vid)
        return 100.0 - 100.0 * float(np.interp(tau_s, t, wh)) / cap


def _mission_clock_s(m: FleetMission) -> float:
    """Mission time across sorties: the sorties flown before plus the current clock."""
    return m.sorties.offset_s + m.clock.mission_time_s


def _request_next(m: FleetMission) -> None:
    """The operator's ``resume`` in SWAP: fly the next sortie (after the preflight)."""
    m.requests.post("next_sortie")


def _pct(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else round(x, 1)


def _figures(m: FleetMission) -> dict[str, Any]:
    """The row of the sortie just landed: mission clock span, vehicles, captures, battery
    (reported % at its mission clock start and at the end, planned use: the model's energy as
    a share of the capacity, climb and landing included)."""
    s = m.sorties
    k = s.index
    before = s.figures[-1]["captures_taken_total"] if s.figures else 0
    planned_before = sum(f["captures_planned"] for f in s.figures)
    need = {vid: s.need_pct(k, vid) for vid in m.ids if vid in
            {v.id for v in s.current.vehicles}}
    start = s.battery_start_pct.get(k, {})
    return {"sortie": k + 1, "sorties": s.n, "duration_s": round(m.clock.mission_time_s, 3),
            "mission_clock_start_s": round(s.offset_s, 3),
            "mission_clock_end_s": round(s.offset_s + m.clock.mission_time_s, 3),
            "vehicles": [v.id for v in s.current.vehicles if v.id in m.vehicles],
            "battery_pct_start": {vid: _pct(p) for vid, p in start.items()},
            "battery_planned_pct": {vid: _pct(None if p is None else
                                              p - s.battery.reserve_pct)
                                    for vid, p in need.items()},
            "captures_planned": m.captures.planned + m.captures_not_flown - planned_before,
            "captures_taken": m.captures.taken - before,
            "captures_taken_total": m.captures.taken,
            "battery_pct_end": {vid: (None if not math.isfinite(v.battery_pct)
                                      else round(v.battery_pct, 1))
                                for vid, v in m.vehicles.items()}}


def _end_sortie(m: FleetMission) -> None:
    """Record the figures of the sortie just landed; its mission clock stops there (the
    clock runs across sorties, the time on the ground is not mission time)."""
    m.clock.freeze()
    row = _figures(m)
    m.sorties.figures.append(row)
    m.emit("sortie_done", f"sortie {row['sortie']} of {m.sorties.n} done: "
           f"{row['captures_taken']}/{row['captures_planned']} captures, "
           f"{row['duration_s']:.0f} s", sortie=row)


async def _swap(m: FleetMission) -> bool:
    """SWAP between two sorties (see the module docstring): True to fly the next sortie (it is
    loaded), False when the operator ended the mission here (phase ``landed`` / ``aborted``)."""
    s = m.sorties
    nxt = s.index + 1
    if _pending(m):  # a vehicle dropped out of the sortie just flown: its work re-split
        await _resplit(m)
        if not s.has_next():
            m.emit("mission_ended", f"nothing left to fly after sortie {nxt}", action="none")
            m.set_phase("landed")
            return False
    ids = [v.id for v in s.plans[nxt].vehicles if v.id not in m.dropped]
    need = {vid: s.need_pct(nxt, vid) for vid in ids}
    m.emit("swap", f"sortie {nxt} of {s.n} flown, every vehicle landed: swap batteries and SD "
           f"cards, then resume to fly sortie {nxt + 1}", sortie=nxt, sorties=s.n,
           next_sortie=nxt + 1, battery_need_pct=need)
    await _save_swap(m)  # a ground station restarted now flies the next sortie
    while True:
        req = m.requests.take()
        if req in ("land", "return", "abort"):
            final = "aborted" if req == "abort" else "landed"
            m.emit("mission_ended", f"the operator ended the mission in SWAP ({req}) after "
                   f"{nxt} of {s.n} sorties", action=req)
            m.set_phase(final)
            return False
        if req == "next_sortie" and ids and await _ready(m, nxt, need):
            _load(m, nxt)
            return True
        await m.requests.wait(0.5)


async def _ready(m: FleetMission, nxt: int, need: dict[str, float | None]) -> bool:
    """Preflight again and every battery above the next sortie's need; an event when not."""
    from fleet.safety.preflight import preflight as run_preflight

    m.set_phase("preflight")
    try:
        await run_preflight({vid: m.vehicles[vid] for vid in need}, m.launch_enu,
                            m.plan.origin, m.tol)
    except FleetError as err:
        m.emit("preflight_failed", f"sortie {nxt + 1}: {err}", level=logging.ERROR,
               failures=getattr(err, "failures", {}))
        m.set_phase("swap")
        return False
    low = {vid: (m.vehicles[vid].battery_pct, p) for vid, p in need.items()
           if p is not None and not m.vehicles[vid].battery_pct >= p}
    if low:
        m.emit("preflight_failed", f"sortie {nxt + 1} needs more battery: " + "; ".join(
            f"{vid} {b:.0f} % < {p:.0f} %" for vid, (b, p) in low.items()),
            level=logging.ERROR, failures={vid: "battery below the sortie's need"
                                           for vid in low})
        m.set_phase("swap")
        return False
    m.emit("preflight_ok", f"preflight passed on every vehicle for sortie {nxt + 1}")
    return True


def _load(m: FleetMission, nxt: int) -> None:
    """Make sortie ``nxt`` (0-based) the one flown: trajectories, captures, clock, duration."""
    s = m.sorties
    s.offset_s = float(s.figures[-1]["mission_clock_end_s"]) if s.figures else \
        s.offset_s + m.clock.mission_time_s
    s.index = nxt
    s.battery_returned.clear()
    for vid, d in list(m.dropped.items()):  # back from a battery return: a new battery
        if d.get("reason") == BATTERY_RETURN_REASON:
            m.dropped.pop(vid)
            m.monitor.ignored.discard(vid)
    plan = s.current
    ids = _flying(m)
    for vid in m.ids:  # no part of this sortie: its conditions do not hold the fleet
        if vid in ids:
            m.monitor.ignored.discard(vid)
        else:
            m.monitor.ignored.add(vid)
    m.vplans = {**m.vplans, **{vid: plan.vehicle(vid) for vid in ids}}
    for vid in ids:
        run = m.runs[vid]
        run.gen.trajectory = m.vplans[vid].trajectory
        m.captures.per_vehicle[vid].captures.extend(
            sorted(m.vplans[vid].captures, key=lambda c: c.t_s))
        run.stream = None
        run.return_path = run.return_gen = None
        run.held_by_us = False
    m.captures.time_offset_s = s.offset_s
    m.duration_s = max(float(m.vplans[vid].trajectory.duration_s) for vid in ids)
    m.clock.reset()
    m.return_clock = None
    m.emit("sortie_start", f"sortie {nxt + 1} of {s.n} loaded ({m.duration_s:.0f} s)",
           sortie=nxt + 1, mission_clock_s=s.offset_s)


