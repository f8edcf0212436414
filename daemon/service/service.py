"""The long-running mission service: ``reconfleet daemon -c CONFIG.yaml``.

One ``Daemon`` owns, for its lifetime (one ``asyncio.TaskGroup``): the zenoh interface, the
planning worker process, the state machine, and while a mission flies the ``FleetMission`` and its
mission directory. Tasks: event pump, command loop, status loop (>= 2 Hz), telemetry loop
(>= 10 Hz, also syncs the state machine with the fleet phase and writes the records), and per
request a planning task or a flight task.

Composition (daemon.service.mission_context): the daemon wires the zenoh interface
(``daemon.service.zenoh_iface.DaemonZenoh``), the publisher
(``daemon.service.publishing.Publisher``: what is
published and recorded) and the controllers (``daemon.service.planning_ops.PlanningController``,
``daemon.service.mission_ops.MissionController``) around one ``MissionContext``; each part is
injected
into the next, and the daemon itself only runs the lifetime, the command loop and the shutdown.

A daemon that starts and finds an unfinished mission that was flying recovers it (state
RECOVERING, ``daemon.service.recovery``).

Commands are carried out by ``daemon.service.commands.CommandHandler``. SIGINT/SIGTERM while
vehicles may fly: never exit with vehicles in offboard and a stale stream
(``daemon.service.shutdown.Shutdown``): the daemon pauses the mission clock (vehicles hold on
their trajectory), waits ``daemon.signal_hold_s``, then lands (``on_signal: land``) or flies the
return legs and lands (``return``), waits until the fleet is down, then exits. A second signal
lands at once. An unexpected exception while a mission may fly lands every vehicle first, is
recorded (status, event, the mission's summary) and makes the exit status non-zero
(``daemon.service.failure.FailurePath``). The parts that reach the vehicles and read time come
from a ``daemon.service.fleet_backend.FleetBackend`` (MAVSDK by default), planning and plan
checks run in a ``daemon.service.workers.Worker`` (the planning process by default).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import signal
import sys
from collections.abc import Callable, Coroutine
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from daemon.config import ReconfleetConfig
from daemon.errors import CommandRejected
from daemon.service.commands import CommandHandler
from daemon.service.failure import FailurePath
from daemon.service.fleet_backend import FleetBackend
from daemon.service.mission_context import MissionContext, MissionFactory
from daemon.service.mission_ops import MissionController
from daemon.service.persistence import unfinished_missions
from daemon.service.planning import PlanningWorker
from daemon.service.planning_ops import PlanLoader, PlanningController, default_plan_loader
from daemon.service.publishing import Publisher
from daemon.service.recovery import RecoveryFactory
from daemon.service.security import daemon_security_entries
from daemon.service.shutdown import Shutdown
from daemon.service.state import StateMachine
from daemon.service.workers import Worker
from daemon.service.zenoh_iface import DaemonZenoh, PendingCommand
from daemon.wire.commands import reply_body

log = logging.getLogger(__name__)
# The event loop waits at most this long for the GIL while a zenoh or MAVSDK thread runs Python
# (CPython's default is 5 ms): a burst of commands handled on zenoh threads stays off the loop.
GIL_SWITCH_INTERVAL_S = 0.001


def daemon_zenoh(config: ReconfleetConfig) -> DaemonZenoh:
    """The daemon's zenoh interface for ``config`` (its ACL entries when secured)."""
    sec = config.zenoh.security
    extra = daemon_security_entries(config.fleet_id, sec) if sec else {}
    return DaemonZenoh(config.zenoh, config.fleet_id, [v.id for v in config.fleet.vehicles],
                       extra, config.daemon.commands)


class Daemon:
    """The composition root and lifetime of the service (see the module docstring).

    ``backend``: how missions reach the vehicles and read time (default MAVSDK and the
    monotonic clock; daemon.service.fleet_backend); ``mission_factory`` / ``recovery_factory``
    default to the backend's. ``worker``: where planning and plan checks run (default the
    planning process, ``planning_worker`` or the config's; daemon.service.workers)."""

    def __init__(self, config: ReconfleetConfig, *, planning_worker: str | None = None,
                 mission_factory: MissionFactory | None = None,
                 recovery_factory: RecoveryFactory | None = None,
                 plan_loader: PlanLoader = default_plan_loader,
                 iface: DaemonZenoh | None = None,
                 notify: Callable[[str], None] | None = None,
                 backend: FleetBackend | None = None,
                 worker: Worker | None = None) -> None:
        self.cfg = config
        backend = backend or FleetBackend()
        missions_dir = Path(config.missions_dir)
        self.missions_dir = missions_dir
        self.ctx = MissionContext(StateMachine(), [v.id for v in config.fleet.vehicles])
        self.iface = iface or daemon_zenoh(config)
        self.worker: Worker = worker or PlanningWorker(planning_worker or
                                                       config.daemon.planning_worker)
        self._notify = notify or (lambda _msg: None)
        self._io = ThreadPoolExecutor(max_workers=1, thread_name_prefix="daemon-io")
        self.publisher = Publisher(config, self.ctx, self.iface, self._io, self._notify,
                                   backend.time_source)
        self.planning = PlanningController(config, self.ctx, self.publisher, self.worker,
                                           self.spawn, plan_loader, missions_dir)
        self.missions = MissionController(
            config, self.ctx, self.publisher, self.worker, self.spawn, missions_dir,
            mission_factory=mission_factory or backend.mission,
            recovery_factory=recovery_factory or backend.recovery, plan_loader=plan_loader)
        self.shutdown = Shutdown(config, self.ctx, self.publisher, self.planning, self.missions,
                                 backend.time_source.now)
        self.failure = FailurePath(self.ctx, self.publisher, self.missions, self.shutdown)
        self.commands = CommandHandler(self.ctx, self.planning, self.missions,
                                       lambda: self.shutdown.stopping)
        self._tg: asyncio.TaskGroup | None = None

    # ---- lifetime -------------------------------------------------------------------------
    def request_stop(self, signum: int | None = None) -> None:
        self.shutdown.request(signum)

    async def run(self) -> int:
        """Serve until stopped; returns the exit status (0 clean, 1 if vehicles not down)."""
        loop = asyncio.get_running_loop()
        sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
        self.ctx.unfinished = unfinished_missions(self.missions_dir)
        await self.iface.open()
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                loop.add_signal_handler(sig, self.request_stop, sig)
        self.worker.start()
        status = 0
        pub = self.publisher
        try:
            async with asyncio.TaskGroup() as tg:
                self._tg = tg
                forever = [tg.create_task(self._guard(c, n)) for c, n in (
                    (self.iface.pump_events(), "event pump"),
                    (self._command_loop(), "command loop"),
                    (pub.status_loop(), "status loop"),
                    (pub.telemetry_loop(self.missions.follow_phase), "telemetry loop"))]
                async with self.failure.owning():  # an exception here lands the fleet first
                    pub.report_unfinished()
                    await self.missions.start_recovery()
                    pub.publish_status()
                    self._notify("READY=1")
                    log.info("daemon ready: fleet %s, %d vehicles, state %s",
                             self.cfg.fleet_id, len(self.ctx.vehicle_ids),
                             self.ctx.sm.state.value)
                    await self.shutdown.requested.wait()
                    self._notify("STOPPING=1")
                    status = await self.shutdown.run()
                for t in forever:
                    t.cancel()
            if self.failure.failed:
                status = max(status, 1)
        finally:
            for sig in (signal.SIGINT, signal.SIGTERM):
                with contextlib.suppress(Exception):
                    loop.remove_signal_handler(sig)
            self.worker.kill()
            await self.missions.close_mission()
            await asyncio.to_thread(self._io.shutdown, True)  # pending state.json writes
            ml = self.ctx.mission_log
            if ml is not None:
                ml.close()  # idempotent (the flight task closes its own log when it ends)
            await self.iface.flush_events()
            await self.iface.close()
        return status

    async def _guard(self, coro: Coroutine[Any, Any, None], name: str) -> None:
        """A lifetime task must not die silently: log, and stop the daemon safely."""
        try:
            await coro
        except asyncio.CancelledError:
            raise
        except Exception as err:
            log.error("%s failed; stopping the daemon safely", name)
            self.failure.record(err, name)  # the exit status is then 1
            self.shutdown.requested.set()

    def spawn(self, coro: Coroutine[Any, Any, None], name: str) -> asyncio.Task[None]:
        """A task in the daemon's TaskGroup (``daemon.service.mission_context.Spawn``)."""
        assert self._tg is not None, "the daemon is not running"
        return self._tg.create_task(self._guard(coro, name), name=name)

    # ---- commands -------------------------------------------------------------------------
    async def _command_loop(self) -> None:
        while True:
            pc = await self.iface.next_command()
            await self._handle(pc)

    async def _handle(self, pc: PendingCommand) -> None:
        """Run one admitted command (validated by daemon.service.command_gate on arrival)."""
        sm = self.ctx.sm
        before = sm.state.value
        try:
            data = await self.apply(pc.verb, pc.command)
            ok, err = True, None
        except CommandRejected as e:
            ok, err, data = False, str(e), {}
        except Exception as e:  # a bug must not kill the command loop
            log.exception("command %s failed", pc.verb)
            ok, err, data = False, f"internal error: {type(e).__name__}", {}
        after = sm.state.value
        body = reply_body(pc.verb, ok, after, before, err, pc.request_id, data)
        await self.iface.reply(pc, ok, body)
        self.publisher.event("command", f"{pc.verb}: {'ok' if ok else err}",
                             data={"verb": pc.verb, "ok": ok, "error": err,
                                   "state_before": before, "state": after,
                                   "client_id": pc.client_id},
                             level="info" if ok else "warning")

    async def apply(self, verb: str, cmd: Any) -> dict[str, Any]:
        """Carry out a validated command (daemon.service.commands.CommandHandler)."""
        return await self.commands.apply(verb, cmd)
