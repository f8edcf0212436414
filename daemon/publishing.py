"""What the daemon publishes and records while it runs: the status (>= 2 Hz, with the event
loop's health), planning / flight progress, the recovery events of unfinished missions, each
vehicle's telemetry on fresh samples (>= 10 Hz), state.json, and the state machine following the
fleet's phase. A mixin of ``daemon.service.Daemon`` (which owns the attributes declared here)."""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from daemon import payloads
from daemon.flight_gate import safety_in_force
from daemon.mission_ops import MissionOps
from daemon.state import PHASE_EVENTS

log = logging.getLogger(__name__)
TELEMETRY_POLL_S = 0.01
FRESH_FRACTION = 0.7
STATE_WRITE_S = 0.5  # state.json (last state, mission time): a crash loses at most this
POSITION_STREAM = "position_velocity_ned"


class Publishing(MissionOps):
    """Status, progress, telemetry and state records (see the module docstring)."""

    unfinished: list[dict[str, Any]]
    _seq: dict[str, int]
    _loop_lag_s: float
    _last_state_write: float
    _recovery_pending: bool
    _io: ThreadPoolExecutor
    _notify: Callable[[str], None]

    def _snapshot(self) -> dict[str, Any] | None:
        m = self.mission
        if m is None:
            return None
        try:
            snap = m.snapshot()
        except Exception:
            log.debug("snapshot failed", exc_info=True)
            return None
        return snap if isinstance(snap, dict) else None

    def status(self) -> dict[str, Any]:
        self._seq["status"] += 1
        planning = dict(self.planning) if self.planning else None
        return payloads.status_payload(
            fleet_id=self.cfg.fleet_id, zid=self.iface.zid if self.iface else "",
            seq=self._seq["status"], state=self.sm.state.value, since_unix=self.sm.since_unix,
            reason=self.sm.reason, aborting=self.sm.aborting, snapshot=self._snapshot(),
            vehicle_ids=self.vehicle_ids,
            mission_id=self.mission_log.directory.name if self.mission_log else None,
            plan={k: v for k, v in self.plan_meta.items() if k != "metrics"}
            if self.plan_meta else None,
            planning=planning, unfinished=self.unfinished, last_error=self.last_error,
            d_safe_m=self.cfg.planner.safety.d_safe_m, safety=safety_in_force(self.cfg))

    def _publish_status(self) -> None:
        if self.iface is not None:
            st = self.status()
            # event-loop health: the largest wake-up delay of the 10 ms telemetry poll since the
            # previous status (a loaded machine or a blocking call shows here)
            st["loop_lag_max_ms"] = round(1000.0 * self._loop_lag_s, 1)
            self._loop_lag_s = 0.0
            self.iface.set_status(st)

    def _publish_progress(self) -> None:
        if self.iface is None:
            return
        caps = (self.plan_meta or {}).get("captures_planned", {})
        self.iface.publish_progress(payloads.progress_payload(
            self.sm.state.value, self._snapshot(), caps, self.planning))

    def _write_state(self, force: bool = False) -> None:
        ml = self.mission_log
        now = time.monotonic()
        due = force or now - self._last_state_write >= STATE_WRITE_S
        if ml is None or ml.finished or not due:
            return
        self._last_state_write = now
        snap = self._snapshot() or {}
        state, mt = self.sm.state.value, float(snap.get("mission_time_s") or 0.0)
        phase, aborting = snap.get("phase"), self.sm.aborting

        def write() -> None:  # fsync: in the one I/O thread, in order, off the loop
            try:
                ml.state(state, mt, fleet_phase=phase, aborting=aborting)
            except (OSError, ValueError) as err:
                log.warning("cannot write state.json: %s", err)

        self._io.submit(write)

    def _report_unfinished(self) -> None:
        """Log the missions that did not finish; the events go out once someone listens."""
        for u in self.unfinished:
            log.warning("mission %s did not finish: last state %s at mission time %s s",
                        u["mission_id"], u.get("state"), u.get("mission_time_s"))
        self._recovery_pending = bool(self.unfinished)

    def _publish_recovery(self) -> None:
        """The recovery events, sent when the first subscriber of ``events`` is matched (an
        event published before any client connected would reach nobody). The status carries
        the same list in ``unfinished`` for every client, at any time."""
        if not self._recovery_pending or self.iface is None or not self.iface.events_matched():
            return
        self._recovery_pending = False
        for u in self.unfinished:
            msg = (f"mission {u['mission_id']} did not finish: last state {u.get('state')} at "
                   f"mission time {u.get('mission_time_s')} s")
            self._event("recovery", msg, level="warning", data=u)

    async def _status_loop(self) -> None:
        period = 1.0 / self.cfg.daemon.status_rate_hz
        prog_period = 1.0 / self.cfg.daemon.progress_rate_hz
        nxt = time.monotonic()
        last_prog = 0.0
        while True:
            self._publish_status()
            self._publish_recovery()
            now = time.monotonic()
            if now - last_prog >= prog_period:
                last_prog = now
                self._publish_progress()
            self._notify("WATCHDOG=1")
            nxt += period
            await asyncio.sleep(max(0.0, nxt - time.monotonic()))

    async def _telemetry_loop(self) -> None:
        """Publish each vehicle's telemetry at about ``telemetry_rate_hz``, on fresh samples.

        The loop polls every TELEMETRY_POLL_S. A vehicle is published at the first poll that
        sees a position sample which arrived after 0.7 of its period had elapsed since its last
        publication (PX4 and the simulator send positions at 30 to 50 Hz: the published data is
        then at most one poll old, and the rate stays above telemetry_rate_hz), or after 1.5
        periods without one (a silent vehicle still shows up, with ``link_ok`` false).
        ``t_sample_unix`` is when that position sample arrived at the daemon (MAVSDK callback),
        ``t_daemon_unix`` when the message was published.
        """
        period = 1.0 / self.cfg.daemon.telemetry_rate_hz
        last_pub: dict[str, float] = {}
        last_stats = 0.0
        while True:
            t_sleep = time.monotonic()
            await asyncio.sleep(TELEMETRY_POLL_S)
            now = time.monotonic()
            self._loop_lag_s = max(self._loop_lag_s, now - t_sleep - TELEMETRY_POLL_S)
            m = self.mission
            if m is None:
                continue
            ages = _position_ages(m)
            due = []
            for vid in ages if ages is not None else self.vehicle_ids:
                since = now - last_pub.get(vid, 0.0)
                arrived_after = (ages[vid] <= since - FRESH_FRACTION * period) if ages else \
                    since >= period
                if since >= 1.5 * period or arrived_after:
                    due.append(vid)
            if not due:
                continue
            snap = self._snapshot()
            if snap is None:
                continue
            for vid in due:
                last_pub[vid] = now
            stats = now - last_stats >= 0.95 * period
            if stats:
                last_stats = now
            await self._telemetry_tick(snap, set(due), ages or {}, stats)

    async def _telemetry_tick(self, snap: dict[str, Any], due: set[str], ages: dict[str, float],
                              stats: bool) -> None:
        assert self.iface is not None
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
            tm = payloads.telemetry_payload(vid, v, mt, self._seq["tm"], t_now)
            self.iface.publish_telemetry(vid, tm)
            records.append(tm)
            if self.cfg.daemon.vehicle_liveliness:
                alive = bool(v.get("link_ok"))
                if alive != (vid in self._alive):
                    (self._alive.add if alive else self._alive.discard)(vid)
                    await self.iface.set_vehicle_alive(vid, alive)
        if stats and self.mission_log is not None:
            # wall (monotonic) time: mission time stands still while paused or returning
            self.mission_log.telemetry(time.monotonic(), vs, records)
        self._sync_phase(snap.get("phase") or getattr(self.mission, "phase", None))
        self._write_state()

    def _sync_phase(self, phase: Any) -> None:
        """Follow the fleet's phase CHANGES (edge-triggered: after an operator's resume the
        fleet still says "paused" until its clock ramp ends; that is not a new pause)."""
        if not phase or phase == self._last_phase:
            return
        self._last_phase = str(phase)
        ev = PHASE_EVENTS.get(str(phase))
        if ev is None or (ev in ("landed", "aborted", "failed") and self._flight_running()):
            return  # terminal phases are taken from run()'s result, not from a snapshot
        self._sm_event(ev, f"fleet phase {phase}")


def _position_ages(m: Any) -> dict[str, float] | None:
    """Seconds since each vehicle's last position sample arrived (fleet.vehicle.Vehicle.age_s),
    or None when the mission object does not expose its vehicles."""
    vehicles = getattr(m, "vehicles", None)
    if not isinstance(vehicles, dict):
        return None
    out = {}
    for vid, v in vehicles.items():
        age_fn = getattr(v, "age_s", None)
        if age_fn is None:
            return None
        try:
            out[str(vid)] = float(age_fn(POSITION_STREAM))
        except Exception:
            out[str(vid)] = float("inf")
    return out
