"""The long-running mission service: ``reconfleet daemon -c CONFIG.yaml``.

One ``Daemon`` owns, for its lifetime (one ``asyncio.TaskGroup``): the zenoh interface, the
planning worker process, the state machine, and while a mission flies the ``FleetMission`` and its
mission directory. Tasks: event pump, command loop, status loop (>= 2 Hz), telemetry loop
(>= 10 Hz, also syncs the state machine with the fleet phase and writes the records), and per
request a planning task or a flight task. What is published and recorded is in
``daemon.publishing``, the planning and flight operations in ``daemon.mission_ops``.

A daemon that starts and finds an unfinished mission that was flying recovers it (state
RECOVERING, ``daemon.recovery``).

SIGINT/SIGTERM while vehicles may fly: never exit with vehicles in offboard and a stale stream.
The daemon pauses the mission clock (vehicles hold on their trajectory), waits
``daemon.signal_hold_s``, then lands (``on_signal: land``) or flies the return legs and lands
(``return``), waits until the fleet is down, then exits. A second signal lands at once.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import signal
import sys
import time
from collections.abc import Callable, Coroutine
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from daemon import payloads
from daemon.commands import ReasonCommand, ResumeCommand, reply_body
from daemon.config import ReconfleetConfig
from daemon.errors import CommandRejected
from daemon.mission_ops import (
    MissionFactory,
    PlanLoader,
    default_mission_factory,
    default_plan_loader,
)
from daemon.persistence import MissionLog, unfinished_missions
from daemon.planning import PlanningWorker
from daemon.recovery import RecoveryOps
from daemon.security import daemon_security_entries
from daemon.state import MissionState, StateMachine, Transition
from daemon.zenoh_iface import DaemonZenoh, PendingCommand

log = logging.getLogger(__name__)
S = MissionState
# The event loop waits at most this long for the GIL while a zenoh or MAVSDK thread runs Python
# (CPython's default is 5 ms): a burst of commands handled on zenoh threads stays off the loop.
GIL_SWITCH_INTERVAL_S = 0.001
REFUSALS_REPORT_S = 1.0  # at most one commands_refused event this often


class Daemon(RecoveryOps):
    def __init__(self, config: ReconfleetConfig, *, planning_worker: str | None = None,
                 mission_factory: MissionFactory = default_mission_factory,
                 plan_loader: PlanLoader = default_plan_loader,
                 notify: Callable[[str], None] | None = None) -> None:
        self.cfg = config
        self.sm = StateMachine()
        self.vehicle_ids = [v.id for v in config.fleet.vehicles]
        self.missions_dir = Path(config.missions_dir)
        self.planner = PlanningWorker(planning_worker or config.daemon.planning_worker)
        self._mission_factory = mission_factory
        self._plan_loader = plan_loader
        self._notify = notify or (lambda _msg: None)
        self.iface: DaemonZenoh | None = None
        self.mission: Any = None
        self.mission_log: MissionLog | None = None
        self.plan: Any = None
        self.plan_meta: dict[str, Any] | None = None
        self.planning: dict[str, Any] | None = None
        self.unfinished: list[dict[str, Any]] = []
        self.last_error: str | None = None
        self._tg: asyncio.TaskGroup | None = None
        self._flight_task: asyncio.Task[None] | None = None
        self._plan_task: asyncio.Task[None] | None = None
        self._action_tasks: set[asyncio.Task[None]] = set()
        self._stop = asyncio.Event()
        self._signals = 0
        self._seq = {"event": 0, "status": 0, "tm": 0}
        self._loop: asyncio.AbstractEventLoop | None = None
        self._alive: set[str] = set()
        self._last_state_write = 0.0
        self._recovery_pending = False
        self._last_phase: str | None = None
        self._loop_lag_s = 0.0
        # the pause a resume must name: bumped by every new pause (operator or safety)
        self._pause: dict[str, Any] = {"pause_id": 0, "pause_reason": None}
        self._refusals_reported_s = 0.0
        self._io = ThreadPoolExecutor(max_workers=1, thread_name_prefix="daemon-io")

    # ---- lifetime -------------------------------------------------------------------------
    def request_stop(self, signum: int | None = None) -> None:
        self._signals += 1
        if self._signals == 1:
            log.warning("stop requested (%s)", signal.Signals(signum).name if signum else "api")
        else:
            log.warning("second stop request: landing now")
        self._stop.set()

    async def run(self) -> int:
        """Serve until stopped; returns the exit status (0 clean, 1 if vehicles not down)."""
        self._loop = asyncio.get_running_loop()
        sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
        self.unfinished = unfinished_missions(self.missions_dir)
        sec = self.cfg.zenoh.security
        extra = daemon_security_entries(self.cfg.fleet_id, sec) if sec else {}
        self.iface = DaemonZenoh(self.cfg.zenoh, self.cfg.fleet_id, self.vehicle_ids, extra,
                                 self.cfg.daemon.commands)
        await self.iface.open()
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                self._loop.add_signal_handler(sig, self.request_stop, sig)
        self.planner.start()
        status = 0
        try:
            async with asyncio.TaskGroup() as tg:
                self._tg = tg
                forever = [tg.create_task(self._guard(c, n)) for c, n in (
                    (self.iface.pump_events(), "event pump"),
                    (self._command_loop(), "command loop"),
                    (self._status_loop(), "status loop"),
                    (self._telemetry_loop(), "telemetry loop"))]
                self._report_unfinished()
                await self._start_recovery()
                self._publish_status()
                self._notify("READY=1")
                log.info("daemon ready: fleet %s, %d vehicles, state %s", self.cfg.fleet_id,
                         len(self.vehicle_ids), self.sm.state.value)
                await self._stop.wait()
                self._notify("STOPPING=1")
                status = await self._safe_shutdown()
                for t in forever:
                    t.cancel()
        finally:
            for sig in (signal.SIGINT, signal.SIGTERM):
                with contextlib.suppress(Exception):
                    self._loop.remove_signal_handler(sig)
            self.planner.kill()
            await self._close_mission()
            await asyncio.to_thread(self._io.shutdown, True)  # pending state.json writes
            if self.mission_log is not None and not self.mission_log.finished:
                self.mission_log.close()
            await self.iface.flush_events()
            await self.iface.close()
        return status

    async def _guard(self, coro: Coroutine[Any, Any, None], name: str) -> None:
        """A lifetime task must not die silently: log, and stop the daemon safely."""
        try:
            await coro
        except asyncio.CancelledError:
            raise
        except Exception:
            log.exception("%s failed; stopping the daemon safely", name)
            self.last_error = f"internal error in {name}"
            self._stop.set()

    def _spawn(self, coro: Coroutine[Any, Any, None], name: str) -> asyncio.Task[None]:
        assert self._tg is not None
        task = self._tg.create_task(self._guard(coro, name), name=name)
        self._action_tasks.add(task)
        task.add_done_callback(self._action_tasks.discard)
        return task

    # ---- shutdown -------------------------------------------------------------------------
    async def _safe_shutdown(self) -> int:
        m, ft = self.mission, self._flight_task
        if self._plan_task is not None and not self._plan_task.done():
            self.planner.kill()
            self._plan_task.cancel()
        if m is None or ft is None or ft.done():
            return 0
        st = self.sm.state
        how = self.cfg.daemon.on_signal
        self._event("shutdown", f"stop requested in {st.value}: pause, hold, then {how}",
                    level="warning")
        if st is S.PREFLIGHT:
            ft.cancel()  # not armed yet: stop connecting/preflight
        elif st is S.RECOVERING:  # a recovered mission: its vehicles hold; bring them down
            verb = "return" if how == "return" and self._signals < 2 else "land"
            await self._do_flight_command(verb, "daemon stopping")
        elif st is S.SWAP:  # between sorties, every vehicle on the ground: end the mission
            await self._do_flight_command("land", "daemon stopping")
        elif st in (S.TAKEOFF, S.EXECUTING, S.PAUSED):
            with contextlib.suppress(Exception):
                m.pause()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._wait_more_signals(1),
                                       self.cfg.daemon.signal_hold_s)
            verb = "return" if how == "return" and self._signals < 2 and \
                st is not S.TAKEOFF else "land"
            await self._do_flight_command(verb, "daemon stopping")
        limit = self.cfg.flight.land_timeout_s + 60.0
        t0 = time.monotonic()
        landed_now = False
        while not ft.done() and time.monotonic() - t0 < limit:
            if self._signals >= 2 and not landed_now and self.sm.state is S.RETURNING:
                landed_now = True
                await self._do_flight_command("land", "second stop request")
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(asyncio.shield(ft), 0.5)
        if not ft.done():
            log.error("fleet not down %.0f s after the stop request; exiting anyway", limit)
            self._event("shutdown", "fleet not down in time; vehicles left to their failsafe",
                        level="error")
            ft.cancel()
            return 1
        return 0

    async def _wait_more_signals(self, n: int) -> None:
        while self._signals <= n:
            await asyncio.sleep(0.05)

    # ---- events and status ----------------------------------------------------------------
    def _event(self, kind: str, message: str, *, vehicle_id: str | None = None,
               data: dict[str, Any] | None = None, level: str = "info",
               record: bool = True) -> None:
        self._seq["event"] += 1
        snap = self._snapshot()
        ev = payloads.event_payload(self._seq["event"], kind, message, state=self.sm.state.value,
                                    vehicle_id=vehicle_id, data=data, level=level,
                                    mission_time_s=(snap or {}).get("mission_time_s"))
        if self.iface is not None:
            self.iface.publish_event(ev)
        if record and self.mission_log is not None:
            self.mission_log.event(ev)
        logf = log.warning if level in ("warning", "error") else log.debug
        logf("event %s: %s", kind, message)

    def _on_transition(self, tr: Transition) -> None:
        if not tr.applied or tr.before is tr.after:
            return
        self._event("state", f"{tr.before.value} -> {tr.after.value}: {tr.reason}",
                    data={"from": tr.before.value, "to": tr.after.value, "trigger": tr.trigger,
                          "aborting": self.sm.aborting})
        self._write_state(force=True)
        self._publish_status()

    def _sm_event(self, name: str, reason: str = "") -> None:
        self._on_transition(self.sm.event(name, reason))

    # ---- commands -------------------------------------------------------------------------
    async def _command_loop(self) -> None:
        assert self.iface is not None
        while True:
            pc = await self.iface.next_command()
            await self._handle(pc)

    async def _handle(self, pc: PendingCommand) -> None:
        """Run one admitted command (validated by daemon.command_gate on arrival)."""
        assert self.iface is not None
        before = self.sm.state.value
        try:
            data = await self.apply(pc.verb, pc.command)
            ok, err = True, None
        except CommandRejected as e:
            ok, err, data = False, str(e), {}
        except Exception as e:  # a bug must not kill the command loop
            log.exception("command %s failed", pc.verb)
            ok, err, data = False, f"internal error: {type(e).__name__}", {}
        after = self.sm.state.value
        body = reply_body(pc.verb, ok, after, before, err, pc.request_id, data)
        await self.iface.reply(pc, ok, body)
        self._event("command", f"{pc.verb}: {'ok' if ok else err}",
                    data={"verb": pc.verb, "ok": ok, "error": err, "state_before": before,
                          "state": after, "client_id": pc.client_id},
                    level="info" if ok else "warning")

    # ---- pauses and refusals --------------------------------------------------------------
    def _check_resume(self, cmd: ResumeCommand) -> None:
        """A resume lifts only the pause it names: one sent before a newer pause (a safety
        pause, another operator's) cannot lift that one."""
        cur, why = self._pause["pause_id"], self._pause["pause_reason"]
        if cmd.pause_id is None:
            raise CommandRejected("resume", f"name the pause this answers: pause_id {cur} "
                                  f"({why}) from the status", self.sm.state.value)
        if cmd.pause_id != cur:
            raise CommandRejected("resume", f"answers pause {cmd.pause_id}, but the fleet is "
                                  f"held by pause {cur} ({why}): check the status and resume "
                                  "that one", self.sm.state.value)

    def _flight_event(self, ev: Any) -> None:
        super()._flight_event(ev)
        data = getattr(ev, "data", None) or {}
        kind = str(getattr(ev, "kind", ""))
        if kind in ("paused", "resume_failed", "swap") or data.get("action") in ("pause", "hold"):
            self._pause = {"pause_id": self._pause["pause_id"] + 1,
                           "pause_reason": str(data.get("reason") or kind)}
            log.info("pause %d: %s", self._pause["pause_id"], self._pause["pause_reason"])
            self._publish_status()

    def status(self) -> dict[str, Any]:
        st = super().status()
        st.update(self._pause)
        if self.iface is not None:
            st["commands"] = {"queued": self.iface.gate.queued(),
                              "refused": self.iface.gate.refused_totals()}
        return st

    def _publish_status(self) -> None:
        super()._publish_status()
        now = time.monotonic()
        if self.iface is None or now - self._refusals_reported_s < REFUSALS_REPORT_S:
            return
        self._refusals_reported_s = now
        counts = self.iface.gate.take_unreported()
        if counts:  # one summary event per second at most, not one per refused command
            self._event("commands_refused", f"{sum(counts.values())} commands refused: " +
                        ", ".join(f"{k} {n}" for k, n in sorted(counts.items())),
                        data={"refused": counts}, level="warning")

    async def apply(self, verb: str, cmd: Any) -> dict[str, Any]:
        """Carry out a validated command; raises ``CommandRejected`` with nothing changed."""
        self.sm.check(verb)
        if self._stop.is_set() and verb not in ("land", "abort"):
            raise CommandRejected(verb, "the daemon is shutting down (only land and abort are "
                                  "accepted)", self.sm.state.value)
        if verb == "plan":
            return self._cmd_plan(cmd)
        if verb == "start":
            return await self._cmd_start(cmd)
        if verb == "abort" and self.sm.state is S.PLANNING:
            return self._cancel_planning()
        if verb == "resume":
            self._check_resume(cmd)
        reason = cmd.reason if isinstance(cmd, ReasonCommand) and cmd.reason else verb
        await self._do_flight_command(verb, f"operator: {reason}")
        return {}
