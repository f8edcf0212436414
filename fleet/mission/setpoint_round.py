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
``prepare`` binds each setpoint to its link's send (one ``functools.partial``; for ``send_whole``
the link's ``bind_packed``, with the link's lookups done too) and keeps what the checks compare.
The setpoint thread sends them with ``send_first`` (after ``arm(deadline_s, woke_s)``), the first
thing it does after the wake-up, before the tick is even counted
(``Clock.run_ticks``' ``send_first``): after the wake-up the thread can be preempted, so every
line there is send lateness (measured, bench/send_probe.py: before this the tick's bookkeeping
and the round's set-up took as long as the three C calls). A prepared vehicle then costs a lock,
a few identity checks and that one call. ``send(tick)`` sends the rest: every streaming vehicle
``send_first`` did not send for that deadline (called alone, e.g. by a test, it sends the
prepared ones too, first).

``send_whole`` is ``send_first`` with one check for the whole round instead of several per
vehicle: every writer of what a prepared setpoint depends on (the stream modes, the plan
generators and their inputs, the mission clock's schedule, the dead-man's trip) bumps the
mission's ``SendGate`` epoch (fleet.stream.send_gate), ``prepare`` reads the epoch before it
reads anything, and ``send_whole`` holds the gate's lock (every run's ``send_lock``) from
comparing that one int (and the dead-man's ``tripped``) to the last send. An unchanged epoch
means every ``_valid`` check would pass. It does not replace the dead-man's round: it runs only
when ``DeadMan.quiet_at`` the wake-up (``stream_round`` would neither trip nor count a bridged
round), and a trip sets ``tripped`` under the gate's lock (fleet.safety.deadman states the
guarantee). When it cannot (epoch changed, late, not quiet) it sends nothing and the caller
goes through ``send_first`` and the dead-man as before.

Otherwise (late, another mode, anything changed, nothing prepared) the setpoint is computed
for the time the tick runs, exactly as ``send_round`` does, so a late tick (a stall) never sends
a setpoint computed for a deadline long past.
"""

from __future__ import annotations

import logging
import math
import operator
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import TYPE_CHECKING

from fleet.mission.vehicle_run import StreamMode, _VehicleRun
from fleet.stream.clock import ClockState, Tick
from fleet.stream.setpoints import Setpoint, SetpointGenerator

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


@dataclass(frozen=True, slots=True)
class _Prepared:
    vehicle_id: str
    run: _VehicleRun  # the run it was prepared for (a run replaced meanwhile is not this one)
    gen: SetpointGenerator  # the generator and its inputs it was computed from (identity)
    gen_inputs: tuple[object, ...]
    schedule: object  # the mission clock's rate schedule it was computed with (identity)
    setpoint: Setpoint
    send: Callable[[], None]  # the link's send with the (packed) setpoint bound: one call


def _same(a: tuple[object, ...], b: tuple[object, ...]) -> bool:
    return len(a) == len(b) and all(map(operator.is_, a, b))


class PreparedRound:
    """The setpoint thread's round with the plan's setpoints computed before it sleeps (see the
    module docstring). ``prepare``, ``arm``, ``send_first``, ``rest`` and ``send`` are called
    from that thread only."""

    def __init__(self, m: MissionCore, max_late_s: float, packed: bool = False) -> None:
        self.m = m
        self.max_late_s = max_late_s
        self.packed = packed
        self._deadline_s = math.nan  # what the prepared setpoints are for
        self._epoch = -1  # the gate's epoch read before they were computed
        self._whole: tuple[tuple[str, Callable[[], None]], ...] = ()  # their sends, in order
        self._whole_ids: list[str] = []
        self._prepared: dict[str, _Prepared] = {}
        self._entries: tuple[_Prepared, ...] = ()
        self._armed = (math.nan, math.nan)  # arm(): the wake-up send_first is for
        self._first_deadline_s = math.nan  # the deadline send_first last sent for
        self._first_sent: list[str] = []  # and the vehicles it sent
        self.sent_prepared = 0  # setpoints sent as prepared (figures: bench/bench_fleet.py)
        self.sent_live = 0  # computed at the wake-up (late tick, a change, another mode)
        self.last_sent = 0  # what the last send() sent

    def prepare(self, deadline_s: float) -> None:
        """The plan's setpoint at ``deadline_s`` of every vehicle streaming it now, packed and
        bound to its link's send call, so that the wake-up only checks and calls."""
        m = self.m
        epoch = m.gate.epoch  # first: a change after this read bumps it again
        schedule = m.clock.schedule
        st = m.clock.state_at(deadline_s)
        out: dict[str, _Prepared] = {}
        whole: list[tuple[str, Callable[[], None]]] = []  # send_whole's: the lookups done
        for vid, r in list(m.runs.items()):
            if r.stream != StreamMode.PLAN or r.generator is None:
                continue
            gen = r.gen
            inputs = gen.inputs
            sp = gen.at(st)
            link = m.vehicles[vid]
            if self.packed:
                packed = link.pack_setpoint(sp)
                send = partial(link.send_packed, packed)
                whole.append((vid, link.bind_packed(packed)))
            else:
                send = partial(link.send_setpoint, sp)
                whole.append((vid, send))
            out[vid] = _Prepared(vid, r, gen, inputs, schedule, sp, send)
        self._prepared = out
        self._entries = tuple(out.values())
        self._whole = tuple(whole)
        self._whole_ids = list(out)
        self._deadline_s = deadline_s
        self._epoch = epoch

    def _valid(self, p: _Prepared, deadline_s: float, schedule: object) -> bool:
        """``p`` may go out for ``deadline_s`` (call with ``p.run.send_lock`` held)."""
        r = p.run
        return (self._deadline_s == deadline_s and r.stream == StreamMode.PLAN
                and p.schedule is schedule and r.generator is p.gen
                and self.m.runs.get(p.vehicle_id) is r and _same(p.gen_inputs, p.gen.inputs))

    def arm(self, deadline_s: float, woke_s: float) -> None:
        """The wake-up the next ``send_first`` is for."""
        self._armed = (deadline_s, woke_s)

    def send_first(self) -> None:
        """The prepared setpoints still valid for the armed wake-up, nothing else: what the
        setpoint thread does first after it woke (``Clock.run_ticks``' ``send_first``, through
        the dead-man). A wake-up later than ``max_late_s`` sends none (``send`` computes them
        for the time it runs). ``first_sent`` is what it sent."""
        deadline_s, woke_s = self._armed
        sent: list[str] = []
        self._first_deadline_s, self._first_sent = deadline_s, sent
        if woke_s - deadline_s > self.max_late_s:
            return
        schedule = self.m.clock.schedule  # read once: a pause replaces it
        for p in self._entries:
            with p.run.send_lock:
                if self._valid(p, deadline_s, schedule):
                    try:
                        p.send()
                    except Exception as err:
                        log.debug("%s: setpoint not sent: %s", p.vehicle_id, err)
                    sent.append(p.vehicle_id)
        self.sent_prepared += len(sent)

    def send_whole(self, deadline_s: float, woke_s: float) -> bool:
        """``send_first`` with one check (module docstring), for the wake-up at ``woke_s`` for
        ``deadline_s``: if it is on time, the dead-man is ``quiet_at`` it and, under the gate's
        lock, the epoch is the one the round was prepared with and the dead-man not tripped,
        every prepared setpoint goes out (still under that lock) and it returns True; otherwise
        nothing is sent and it returns False (then ``arm`` and ``send_first`` through the
        dead-man's ``stream_round``)."""
        if (woke_s - deadline_s > self.max_late_s or self._deadline_s != deadline_s
                or not self._whole):
            return False
        m = self.m
        dm = m.deadman
        if not dm.quiet_at(woke_s):
            return False
        gate = m.gate
        with gate.lock:
            if gate.epoch != self._epoch or dm.tripped:
                return False
            for vid, send in self._whole:
                try:
                    send()
                except Exception as err:
                    log.debug("%s: setpoint not sent: %s", vid, err)
        self._first_deadline_s, self._first_sent = deadline_s, self._whole_ids
        self.sent_prepared += len(self._whole_ids)
        return True

    @property
    def first_sent(self) -> int:
        """How many setpoints the last ``send_first`` sent."""
        return len(self._first_sent)

    def _skip(self, tick: Tick) -> list[str]:
        return self._first_sent if self._first_deadline_s == tick.deadline_s else []

    def rest(self, tick: Tick) -> bool:
        """Whether a vehicle streams that ``send_first`` did not send for ``tick``."""
        skip = self._skip(tick)
        return any(r.stream is not None and vid not in skip for vid, r in list(
            self.m.runs.items()))

    def send(self, tick: Tick) -> None:
        """Tick ``tick``'s round but what ``send_first`` sent for it: the prepared setpoints
        where still valid, else computed now (the prepared ones first). ``last_sent``: how
        many it sent."""
        m = self.m
        on_time = tick.lateness_s <= self.max_late_s
        schedule = m.clock.schedule
        skip = self._skip(tick)
        live: list[tuple[str, _VehicleRun]] = []
        n = 0
        for vid, r in list(m.runs.items()):
            if vid in skip:
                continue
            p = self._prepared.get(vid) if on_time else None
            with r.send_lock:
                if r.stream is None:
                    continue
                if p is not None and p.run is r and self._valid(p, tick.deadline_s, schedule):
                    try:
                        p.send()
                    except Exception as err:
                        log.debug("%s: setpoint not sent: %s", vid, err)
                    self.sent_prepared += 1
                    n += 1
                    continue
            live.append((vid, r))
        self.last_sent = n + (self._send_live(tick, live) if live else 0)

    def _send_live(self, tick: Tick, runs: list[tuple[str, _VehicleRun]]) -> int:
        """``runs``' setpoints computed for the time ``tick`` runs, as ``send_round`` does."""
        m = self.m
        rst = m.return_clock.state_at(tick.now_s) if m.return_clock else None
        n = 0
        for vid, r in runs:
            with r.send_lock:
                mode = r.stream
                if mode is None:
                    continue
                sp = _setpoint_for(m, r, mode, tick.now_s, tick.state, rst)
                if sp is not None:
                    _send(m, vid, sp)
                    self.sent_live += 1
                    n += 1
        return n
