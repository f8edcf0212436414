"""One round of setpoints to every streaming vehicle of a mission, and the round the setpoint
thread prepares before it sleeps.

``send_round(m, now_s, st)`` sends every streaming vehicle the setpoint for ``now_s`` (``st``:
the mission clock then), each vehicle under its ``VehicleRun.send_lock`` with its stream mode
read once under it (so nothing is sent once ``stop_stream`` returned). It is what the event-loop
ticks and the dead-man's bridge send, and what the setpoint thread falls back to.

``PreparedRound`` is the setpoint thread's round (fleet.stream.ticker, ``FlightTolerances.
setpoint_prepare``). What a PX4 developer cares about is when the setpoint leaves, relative to
its deadline; the work between the wake-up and the send is part of that lateness and holds the
GIL while other threads want it. So ``prepare(deadline_s)`` runs before the thread sleeps and
computes, for every vehicle streaming the plan, the setpoint at the clock state of the next
deadline; at the wake-up, ``send(tick)`` only sends it, under the same lock and checks as
``send_round``, when

- the tick is late by at most ``max_late_s`` (``FlightTolerances.
  setpoint_prepared_max_late_s``: the setpoint is then at most that old), and
- nothing it was computed from changed meanwhile: the stream mode, the generator object, its
  trajectory and parameters (``SetpointGenerator.inputs``), the mission clock's rate schedule
  (``Clock.schedule``: a pause, a resume or a freeze replaces it), compared by identity.

With ``packed`` (``FlightTolerances.setpoint_send_gil_held``) ``prepare`` also packs each
setpoint for the link (``VehicleLink.pack_setpoint``: MAVSDK's C structs) and ``send`` hands it
over with ``send_packed``, which keeps the GIL through the C call (fleet.link.offboard_direct):
the round then takes the GIL once at the wake-up instead of once more after every vehicle's send.

Otherwise (late, another mode, anything changed, nothing prepared) the setpoint is computed
for the time the tick runs, exactly as ``send_round`` does, so a late tick (a stall) never sends
a setpoint computed for a deadline long past.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from fleet.mission.vehicle_run import StreamMode, _VehicleRun
from fleet.stream.clock import ClockState, Tick
from fleet.stream.setpoints import Setpoint

if TYPE_CHECKING:
    from fleet.mission.core import MissionCore

log = logging.getLogger(__name__)


def _setpoint_for(m: MissionCore, r: _VehicleRun, mode: StreamMode | str, now_s: float,
                 st: ClockState, rst: ClockState | None) -> Setpoint | None:
    """The setpoint of ``r``'s vehicle streaming ``mode`` at ``now_s`` (``st``: the mission
    clock then, ``rst``: the return clock's); None when the mode has nothing to send. Call with
    ``r.send_lock`` held."""
    gen = r.gen
    if mode == StreamMode.HOVER:
        hover = r.hover_enu
        assert hover is not None
        return gen.hold_at(hover, float(gen.trajectory.yaw(0.0, 0)))
    if mode == StreamMode.RETURN and rst is not None and r.return_gen is not None:
        return r.return_gen.at(rst)
    rejoin = m.rejoin_clock
    if mode == StreamMode.REJOIN and rejoin is not None and r.rejoin_gen is not None:
        return r.rejoin_gen.at(rejoin.state_at(now_s))
    if mode == StreamMode.HOME:  # its own return (fleet.mission.battery_return)
        home_clock, home_gen = r.home_clock, r.home_gen
        if home_clock is None or home_gen is None:
            return None
        return home_gen.at(home_clock.state_at(now_s))
    return gen.at(st)


def _send(m: MissionCore, vid: str, sp: Setpoint) -> None:
    try:
        m.vehicles[vid].send_setpoint(sp)
    except Exception as err:
        log.debug("%s: setpoint not sent: %s", vid, err)


def _send_packed(m: MissionCore, vid: str, packed: Any) -> None:
    try:
        m.vehicles[vid].send_packed(packed)
    except Exception as err:
        log.debug("%s: setpoint not sent: %s", vid, err)


def _send_round(m: MissionCore, now_s: float, st: ClockState) -> None:
    """Every streaming vehicle's setpoint for ``now_s`` (see the module docstring)."""
    rst = m.return_clock.state_at(now_s) if m.return_clock else None
    for vid, r in list(m.runs.items()):
        with r.send_lock:
            mode = r.stream
            if mode is None:
                continue
            sp = _setpoint_for(m, r, mode, now_s, st, rst)
            if sp is not None:
                _send(m, vid, sp)


@dataclass(frozen=True)
class _Prepared:
    deadline_s: float
    inputs: tuple[object, ...]  # what the setpoint was computed from (compared by identity)
    setpoint: Setpoint
    packed: Any  # VehicleLink.pack_setpoint's, or None (sent with send_setpoint)


def _plan_inputs(m: MissionCore, r: _VehicleRun) -> tuple[object, ...]:
    gen = r.gen
    return (gen, m.clock.schedule, *gen.inputs)


def _same(a: tuple[object, ...], b: tuple[object, ...]) -> bool:
    return len(a) == len(b) and all(x is y for x, y in zip(a, b, strict=True))


class PreparedRound:
    """The setpoint thread's round with the plan's setpoints computed before it sleeps (see the
    module docstring). ``prepare`` and ``send`` are called from that thread only."""

    def __init__(self, m: MissionCore, max_late_s: float, packed: bool = False) -> None:
        self.m = m
        self.max_late_s = max_late_s
        self.packed = packed
        self._prepared: dict[str, _Prepared] = {}
        self.sent_prepared = 0  # setpoints sent as prepared (figures: bench/bench_fleet.py)
        self.sent_live = 0  # computed at the wake-up (late tick, a change, another mode)

    def prepare(self, deadline_s: float) -> None:
        """The plan's setpoint at ``deadline_s`` of every vehicle streaming it now."""
        m = self.m
        st = m.clock.state_at(deadline_s)
        out: dict[str, _Prepared] = {}
        for vid, r in list(m.runs.items()):
            if r.stream != StreamMode.PLAN or r.generator is None:
                continue
            inputs = _plan_inputs(m, r)
            sp = r.gen.at(st)
            out[vid] = _Prepared(deadline_s, inputs, sp,
                                 m.vehicles[vid].pack_setpoint(sp) if self.packed else None)
        self._prepared = out

    def send(self, tick: Tick) -> None:
        """Tick ``tick``'s round: the prepared setpoints where still valid, else computed now."""
        m = self.m
        prepared = self._prepared
        on_time = tick.lateness_s <= self.max_late_s
        rst = None
        rst_done = False
        for vid, r in list(m.runs.items()):
            with r.send_lock:
                mode = r.stream
                if mode is None:
                    continue
                p = prepared.get(vid)
                if (on_time and p is not None and mode == StreamMode.PLAN
                        and p.deadline_s == tick.deadline_s
                        and _same(p.inputs, _plan_inputs(m, r))):
                    if p.packed is not None:
                        _send_packed(m, vid, p.packed)
                    else:
                        _send(m, vid, p.setpoint)
                    self.sent_prepared += 1
                    continue
                if not rst_done:
                    rst = m.return_clock.state_at(tick.now_s) if m.return_clock else None
                    rst_done = True
                sp = _setpoint_for(m, r, mode, tick.now_s, tick.state, rst)
                if sp is not None:
                    _send(m, vid, sp)
                    self.sent_live += 1
