"""What the daemon publishes and records while it runs: the status (>= 2 Hz, with the event
loop's health), planning / flight progress, events, the recovery events of unfinished missions,
each vehicle's telemetry on fresh samples (>= 10 Hz) and state.json. ``Publisher`` implements
``daemon.service.mission_context.MissionOutput`` for the controllers; it reads the
``MissionContext``
they write and publishes through the zenoh interface
(``daemon.service.zenoh_iface.DaemonZenoh``)."""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from daemon.config import ReconfleetConfig
from daemon.service.flight_gate import safety_in_force
from daemon.service.mission_context import MissionContext
from daemon.service.persistence import MissionLog
from daemon.service.state import Transition
from daemon.service.zenoh_iface import DaemonZenoh
from daemon.wire import payloads
from daemon.wire.models import Level, StatusPayload
from fleet.stream import MonotonicTime, TimeSource

log = logging.getLogger(__name__)
TELEMETRY_POLL_S = 0.01
FRESH_FRACTION = 0.7
STATE_WRITE_S = 0.5  # state.json (last state, mission time): a crash loses at most this
REFUSALS_REPORT_S = 1.0  # at most one commands_refused event this often
FollowPhase = Callable[[str | None], None]


class Publisher:
    """Status, progress, events, telemetry and state records (see the module docstring)."""

    def __init__(self, cfg: ReconfleetConfig, ctx: MissionContext, iface: DaemonZenoh,
                 io: ThreadPoolExecutor, notify: Callable[[str], None],
                 time_source: TimeSource | None = None) -> None:
        """``time_source``: the clock of the periodic work, the one of the loop the daemon
        runs on (daemon.service.fleet_backend.FleetBackend.time_source; default monotonic)."""
        self.cfg = cfg
        self._now = (time_source or MonotonicTime()).now
        self.ctx = ctx
        self.iface = iface
        self._io = io  # the one I/O thread: state.json writes, in order, off the loop
        self._notify = notify
        self._seq = {"event": 0, "status": 0, "tm": 0}
        self._loop_lag_s = 0.0
        self._last_state_write = 0.0
        self._recovery_pending = False
        self._refusals_reported_s = 0.0
        self._alive: set[str] = set()

    # ---- events and transitions (MissionOutput) -------------------------------------------
    def event(self, kind: str, message: str, *, vehicle_id: str | None = None,
              data: dict[str, Any] | None = None, level: Level = "info",
              record: bool = True) -> None:
        self._event(kind, message, vehicle_id=vehicle_id, data=data, level=level,
                    record=record)

    def _event(self, kind: str, message: str, *, vehicle_id: str | None = None,
               data: dict[str, Any] | None = None, level: Level = "info",
               record: bool = True, tr: Transition | None = None) -> None:
        """The event, naming the state it happened in (the state ``tr`` led to, if given)
        and that state's number (``state_seq``, daemon.wire.models, Ordering)."""
        ctx = self.ctx
        self._seq["event"] += 1
        snap = ctx.snapshot()
        state, state_seq = ((ctx.sm.state.value, ctx.sm.state_seq) if tr is None else
                            (tr.after.value, tr.state_seq))
        ev = payloads.build_event(self._seq["event"], kind, message, state=state,
                                  state_seq=state_seq, vehicle_id=vehicle_id, data=data,
                                  level=level, mission_time_s=(snap or {}).get("mission_time_s"))
        if record and ctx.mission_log is not None:  # on disk before it is announced
            ctx.mission_log.event(ev.wire())
        self.iface.publish_event(ev)
        logf = log.warning if level in ("warning", "error") else log.debug
        logf("event %s: %s", kind, message)

    def transition(self, tr: Transition) -> None:
        if not tr.applied or tr.before is tr.after:
            return
        self._event("state", f"{tr.before.value} -> {tr.after.value}: {tr.reason}",
                    data={"from": tr.before.value, "to": tr.after.value,
                          "trigger": tr.trigger, "aborting": self.ctx.sm.aborting}, tr=tr)
        self.write_state(force=True)
        self.publish_status()

    def serve_plan(self, plan_bytes: bytes | None) -> None:
        self.iface.set_plan(plan_bytes)

    async def release_vehicles(self) -> None:
        for vid in list(self._alive):
            self._alive.discard(vid)
            await self.iface.set_vehicle_alive(vid, False)

    # ---- status ---------------------------------------------------------------------------
    def status(self) -> StatusPayload:
        ctx = self.ctx
        self._seq["status"] += 1
        planning = dict(ctx.planning) if ctx.planning else None
        ml = ctx.mission_log
        recovery = None
        if ctx.recovery is not None:
            recovery = dict(ctx.recovery)
            m = ctx.mission
            if recovery.get("active") and m is not None:
                recovery["vehicles"] = {vid: v.recovery_report()
                                        for vid, v in m.fleet_snapshot().vehicles.items()}
        gate = self.iface.gate
        snap = ctx.snapshot()
        return payloads.build_status(
            fleet_id=self.cfg.fleet_id, zid=self.iface.zid, seq=self._seq["status"],
            state=ctx.sm.state.value, state_seq=ctx.sm.state_seq,
            since_unix=ctx.sm.since_unix, reason=ctx.sm.reason,
            aborting=ctx.sm.aborting, snapshot=snap, vehicle_ids=ctx.vehicle_ids,
            mission_id=ml.directory.name if ml else None,
            plan={k: v for k, v in ctx.plan_meta.items() if k != "metrics"}
            if ctx.plan_meta else None,
            planning=planning, unfinished=ctx.unfinished, last_error=ctx.last_error,
            d_safe_m=self.cfg.planner.safety.d_safe_m, safety=safety_in_force(self.cfg),
            pause_id=ctx.pause_id, pause_reason=ctx.pause_reason,
            commands={"queued": gate.queued(), "refused": gate.refused_totals()},
            **({"recovery": recovery} if recovery is not None else {}),
            **duplicate_autopilot_status(snap))

    def publish_status(self) -> None:
        st = self.status()
        # event-loop health: the largest wake-up delay of the 10 ms telemetry poll since the
        # previous status (a loaded machine or a blocking call shows here)
        st = st.model_copy(update={"loop_lag_max_ms": round(1000.0 * self._loop_lag_s, 1)})
        self._loop_lag_s = 0.0
        self.iface.set_status(st)
        self._report_refusals()

    def _report_refusals(self) -> None:
        now = self._now()
        if now - self._refusals_reported_s < REFUSALS_REPORT_S:
            return
        self._refusals_reported_s = now
        counts = self.iface.gate.take_unreported()
        if counts:  # one summary event per second at most, not one per refused command
            self.event("commands_refused", f"{sum(counts.values())} commands refused: " +
                       ", ".join(f"{k} {n}" for k, n in sorted(counts.items())),
                       data={"refused": counts}, level="warning")

    def publish_progress(self) -> None:
        ctx = self.ctx
        caps = (ctx.plan_meta or {}).get("captures_planned", {})
        self.iface.publish_progress(payloads.build_progress(
            ctx.sm.state.value, ctx.snapshot(), caps, ctx.planning))

    def write_state(self, force: bool = False) -> None:
        ml = self.ctx.mission_log
        now = self._now()
        due = force or now - self._last_state_write >= STATE_WRITE_S
        if ml is None or ml.finished or not due:
            return
        self._last_state_write = now
        self._io.submit(self._state_write(ml, self.ctx.sm.state.value, final=False))

    async def write_final_state(self, state: str) -> None:
        """state.json with the mission's terminal ``state`` (e.g. "LANDED"), in the one I/O
        thread after every write queued before it, awaited: written before the summary, so a
        finished mission's state.json never keeps a state from before its end."""
        ml = self.ctx.mission_log
        if ml is None or ml.finished:
            return
        await asyncio.get_running_loop().run_in_executor(
            self._io, self._state_write(ml, state, final=True))

    def _state_write(self, ml: MissionLog, state: str, final: bool) -> Callable[[], None]:
        """One state.json write of ``state`` with the status's mission time and phase, taken
        now, to run in the one I/O thread (fsync: in order, off the loop)."""
        snap = self.ctx.snapshot() or {}
        mt, phase = float(snap.get("mission_time_s") or 0.0), snap.get("phase")
        aborting = self.ctx.sm.aborting
        #: the sortie flown (plans with sorties): a return recorded with it and a sorties.json
        #: for the next one mean the fleet reached SWAP (daemon.service.swap_recovery)
        sortie = {"sortie": snap["sortie"]} if isinstance(snap.get("sortie"), int) else {}
        seq = ml.state_seq()  # numbered now, with the state it writes (one writer, in order)

        def write() -> None:
            try:
                ml.state(state, mt, final=final, seq=seq, fleet_phase=phase, aborting=aborting,
                         **sortie)
            except (OSError, ValueError) as err:
                log.warning("cannot write state.json: %s", err)

        return write

    # ---- unfinished missions --------------------------------------------------------------
    def report_unfinished(self) -> None:
        """Log the missions that did not finish; the events go out once someone listens."""
        for u in self.ctx.unfinished:
            log.warning("mission %s did not finish: last state %s at mission time %s s",
                        u["mission_id"], u.get("state"), u.get("mission_time_s"))
        self._recovery_pending = bool(self.ctx.unfinished)

    def _publish_recovery(self) -> None:
        """The recovery events, sent when the first subscriber of ``events`` is matched (an
        event published before any client connected would reach nobody). The status carries
        the same list in ``unfinished`` for every client, at any time."""
        if not self._recovery_pending or not self.iface.events_matched():
            return
        self._recovery_pending = False
        for u in self.ctx.unfinished:
            msg = (f"mission {u['mission_id']} did not finish: last state {u.get('state')} at "
                   f"mission time {u.get('mission_time_s')} s")
            self.event("recovery", msg, level="warning", data=u)

    # ---- loops ----------------------------------------------------------------------------
    async def status_loop(self) -> None:
        period = 1.0 / self.cfg.daemon.status_rate_hz
        prog_period = 1.0 / self.cfg.daemon.progress_rate_hz
        nxt = self._now()
        last_prog = 0.0
        while True:
            self.publish_status()
            self._publish_recovery()
            now = self._now()
            if now - last_prog >= prog_period:
                last_prog = now
                self.publish_progress()
            self._notify("WATCHDOG=1")
            nxt += period
            await asyncio.sleep(max(0.0, nxt - self._now()))

    async def telemetry_loop(self, follow_phase: FollowPhase) -> None:
        """Publish each vehicle's telemetry at about ``telemetry_rate_hz``, on fresh samples.

        The loop polls every TELEMETRY_POLL_S. A vehicle is published at the first poll that
        sees a position sample which arrived after 0.7 of its period had elapsed since its last
        publication (PX4 and the simulator send positions at 30 to 50 Hz: the published data is
        then at most one poll old, and the rate stays above telemetry_rate_hz), or after 1.5
        periods without one (a silent vehicle still shows up, with ``link_ok`` false).
        ``t_sample_unix`` is when that position sample arrived at the daemon (MAVSDK callback),
        ``t_daemon_unix`` when the message was published (wall clock stamps; the loop's own
        periods and the telemetry statistics' times are on the injected ``time_source``).
        ``follow_phase`` is told the fleet's phase at every publication (the state machine
        follows it, daemon.service.mission_ops).
        """
        period = 1.0 / self.cfg.daemon.telemetry_rate_hz
        last_pub: dict[str, float] = {}
        last_stats = 0.0
        while True:
            t_sleep = self._now()
            await asyncio.sleep(TELEMETRY_POLL_S)
            now = self._now()
            self._loop_lag_s = max(self._loop_lag_s, now - t_sleep - TELEMETRY_POLL_S)
            m = self.ctx.mission
            if m is None:
                continue
            ages = m.position_ages_s()
            due = []
            for vid, age in ages.items():
                since = now - last_pub.get(vid, 0.0)
                if since >= 1.5 * period or age <= since - FRESH_FRACTION * period:
                    due.append(vid)
            if not due:
                continue
            snap = self.ctx.snapshot()
            if snap is None:
                continue
            for vid in due:
                last_pub[vid] = now
            stats = now - last_stats >= 0.95 * period
            if stats:
                last_stats = now
            await self._telemetry_tick(snap, set(due), ages, stats)
            follow_phase(snap.get("phase") or m.phase)

    async def _telemetry_tick(self, snap: dict[str, Any], due: set[str], ages: dict[str, float],
                              stats: bool) -> None:
        t_now = time.time()
        mt = snap.get("mission_time_s")
        vs = payloads.vehicles_of(snap)
        records = []
        for vid, v in vs.items():
            if vid not in due:
                continue
            self._seq["tm"] += 1
            age = ages.get(vid)
            v = {**v, "t_unix": t_now - age} if age is not None and age < 5.0 else v
            tm = payloads.build_telemetry(vid, v, mt, self._seq["tm"], t_now)
            self.iface.publish_telemetry(vid, tm)
            records.append(tm.wire())
            if self.cfg.daemon.vehicle_liveliness:
                alive = bool(v.get("link_ok"))
                if alive != (vid in self._alive):
                    (self._alive.add if alive else self._alive.discard)(vid)
                    await self.iface.set_vehicle_alive(vid, alive)
        ml = self.ctx.mission_log
        if stats and ml is not None:
            # wall (monotonic) time: mission time stands still while paused or returning
            ml.telemetry(self._now(), vs, records)
        self.write_state()


def duplicate_autopilot_status(snap: dict[str, Any] | None) -> dict[str, Any]:
    """The status's ``duplicate_autopilot`` from the mission's snapshot (none: absent)."""
    twins = (snap or {}).get("duplicate_autopilot")
    return {"duplicate_autopilot": dict(twins)} if twins else {}
