"""The daemon's zenoh side: one session, the key space, publishers, queryables, liveliness.

Key space (all under ``reconfleet/<fleet_id>/``, JSON payloads with a ``schema`` field; the full
reference with example payloads is in the README):

- ``status``            put at ``daemon.status_rate_hz`` (>= 2 Hz) and on every state change;
                         also a queryable answering the latest status at once (late joiners);
- ``vehicles/<id>/telemetry``  put at ``daemon.telemetry_rate_hz`` (>= 10 Hz) while connected;
- ``mission/progress``  put at ``daemon.progress_rate_hz`` and on changes;
- ``events``            reliable, ``CongestionControl.BLOCK``; queued in a bounded queue
                         (``zenoh.event_queue_max``, daemon.service.event_queue: a full one
                         drops the oldest info event, never a state or safety event);
- ``plan``              queryable: the current plan file (``reconfleet.plan/1`` JSON);
- ``cmd/<verb>``        queryables (one declaration on ``cmd/**``): see ``daemon.wire.commands``;
- ``alive/daemon``, ``alive/vehicles/<id>``  liveliness tokens.

Threading: zenoh calls the callbacks on its own threads. The status and plan queryables answer
from immutable bytes swapped in by the loop (no loop round trip); command queries are handed to
the asyncio loop only once ``daemon.service.command_gate`` admitted them (validated, within the
client's
rate, not expired, room in the bounded priority queue); a refused one is answered on the zenoh
thread at once and never reaches the loop. The loop is woken with ``loop.call_soon_threadsafe``
and answers there (``reply`` and ``drop`` run in a worker thread, so the loop never blocks and
the Query is released as soon as it is answered). Opening, closing, undeclaring and every
BLOCK put run through ``asyncio.to_thread``.
Every callback catches and logs its exceptions.
"""

from __future__ import annotations

import asyncio
import logging
import time
from typing import Any

import zenoh

from daemon.config import CommandLimits, ZenohConfig
from daemon.errors import DaemonError
from daemon.service.command_gate import CommandGate, Refusal, Ticket, client_id_of
from daemon.service.event_queue import EventQueue
from daemon.wire.commands import reply_body
from daemon.wire.models import (  # noqa: F401  (the schema names, re-exported)
    EVENT_SCHEMA,
    PROGRESS_SCHEMA,
    STATUS_SCHEMA,
    TELEMETRY_SCHEMA,
    EventPayload,
    ProgressPayload,
    StatusPayload,
    TelemetryPayload,
    WirePayload,
)
from daemon.wire.zenoh_keys import KeySpace, dumps, session_config

log = logging.getLogger(__name__)


PendingCommand = Ticket  # a command query from its arrival to its reply


class DaemonZenoh:
    """The daemon's session and everything declared on it."""

    def __init__(self, zc: ZenohConfig, fleet_id: str, vehicle_ids: list[str],
                 extra_entries: dict[str, Any] | None = None,
                 limits: CommandLimits | None = None) -> None:
        self.keys = KeySpace(fleet_id)
        self._zc = zc
        self._extra = extra_entries or {}
        self._vehicle_ids = list(vehicle_ids)
        self._session: zenoh.Session | None = None
        self._zid = ""
        self._loop: asyncio.AbstractEventLoop | None = None
        self._pubs: dict[str, zenoh.Publisher] = {}
        self._decls: list[Any] = []
        self._vehicle_tokens: dict[str, zenoh.LivelinessToken] = {}
        self._status_bytes: bytes = dumps({"schema": STATUS_SCHEMA, "state": "STARTING"})
        self._plan_bytes: bytes | None = None
        self.gate = CommandGate(limits or CommandLimits())
        self._state = "STARTING"  # for replies given on zenoh threads
        self._command_ready: asyncio.Event | None = None
        #: events waiting for ``pump_events``: bounded, safety never dropped
        self.events = EventQueue(zc.event_queue_max)

    # ---- lifetime -------------------------------------------------------------------------
    async def open(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._command_ready = asyncio.Event()
        conf = session_config(self._zc, self._extra)
        try:
            self._session = await asyncio.to_thread(zenoh.open, conf)
        except zenoh.ZError as err:
            raise DaemonError(f"cannot open the zenoh session ({self._zc.mode}, listen "
                              f"{self._zc.listen}, connect {self._zc.connect}): {err}") from err
        self._zid = str(self._session.zid())
        if self._state == "STARTING":  # a query before the first status names this daemon too
            self._status_bytes = dumps(self._named(StatusPayload(state="STARTING", seq=0)))
        await asyncio.to_thread(self._declare)
        log.info("zenoh session %s open (%s, listen %s, connect %s), keys under %s/",
                 self.zid, self._zc.mode, self._zc.listen, self._zc.connect, self.keys.root)

    def _declare(self) -> None:
        s = self._session
        assert s is not None
        js = zenoh.Encoding.APPLICATION_JSON
        drop, block = zenoh.CongestionControl.DROP, zenoh.CongestionControl.BLOCK
        self._pubs["status"] = s.declare_publisher(self.keys.status, encoding=js,
                                                   congestion_control=drop)
        self._pubs["progress"] = s.declare_publisher(self.keys.progress, encoding=js,
                                                     congestion_control=drop)
        self._pubs["events"] = s.declare_publisher(
            self.keys.events, encoding=js, congestion_control=block,
            priority=zenoh.Priority.INTERACTIVE_HIGH, reliability=zenoh.Reliability.RELIABLE)
        for vid in self._vehicle_ids:
            self._pubs[f"tm/{vid}"] = s.declare_publisher(
                self.keys.telemetry(vid), encoding=js, congestion_control=drop, express=True)
        self._decls.append(s.declare_queryable(self.keys.status, self._on_status_query))
        self._decls.append(s.declare_queryable(self.keys.plan, self._on_plan_query))
        self._decls.append(s.declare_queryable(self.keys.cmd_all, self._on_cmd_query))
        self._decls.append(s.liveliness().declare_token(self.keys.alive_daemon))

    async def close(self) -> None:
        """Undeclare everything and close the session (off the loop)."""
        s, self._session = self._session, None
        if s is None:
            return
        objs = [*self._vehicle_tokens.values(), *self._decls, *self._pubs.values()]
        self._vehicle_tokens.clear()
        self._decls.clear()
        self._pubs.clear()

        def _close() -> None:
            for o in objs:
                try:
                    o.undeclare()
                except Exception:  # already gone with a dying session
                    log.debug("undeclare failed", exc_info=True)
            s.close()

        await asyncio.to_thread(_close)
        for pc in self.gate.drain():  # answer what is left so no caller waits
            self._reply_sync(pc, False, reply_body(pc.verb, False, self._state, self._state,
                                                   "daemon shutting down", pc.request_id))
        log.info("zenoh session closed")

    @property
    def zid(self) -> str:
        """This session's zenoh id (kept after close: the last events still name it)."""
        return self._zid

    # ---- zenoh-thread callbacks -----------------------------------------------------------
    def _on_status_query(self, query: zenoh.Query) -> None:
        try:
            query.reply(self.keys.status, self._status_bytes,
                        encoding=zenoh.Encoding.APPLICATION_JSON)
        except Exception:
            log.exception("status query failed")
        finally:
            query.drop()

    def _on_plan_query(self, query: zenoh.Query) -> None:
        try:
            data = self._plan_bytes
            if data is None:
                query.reply_err(dumps({"ok": False, "error": "no plan yet"}))
            else:
                query.reply(self.keys.plan, data, encoding=zenoh.Encoding.APPLICATION_JSON)
        except Exception:
            log.exception("plan query failed")
        finally:
            query.drop()

    def _on_cmd_query(self, query: zenoh.Query) -> None:
        try:
            key = str(query.key_expr)
            prefix = self.keys.root + "/cmd/"
            verb = key[len(prefix):] if key.startswith(prefix) else ""
            valid = bool(verb) and all(c not in verb for c in "*$/")
            payload = query.payload.to_bytes() if query.payload is not None else None
            att = query.attachment
            pc = Ticket(query, verb if valid else key, payload, time.time(), valid,
                        client_id_of(att.to_bytes() if att is not None else None))
            loop = self._loop
            if loop is None or loop.is_closed() or self._session is None:
                self._reply_sync(pc, False, reply_body(pc.verb, False, self._state, self._state,
                                                       "daemon not running"))
                return
            refusals = self.gate.admit(pc, self._state)
            for r in refusals:
                self._refuse(r)
            if not any(r.ticket is pc for r in refusals):
                loop.call_soon_threadsafe(self._wake)
        except Exception:
            log.exception("command query failed")
            query.drop()

    def _refuse(self, r: Refusal) -> None:
        # no log line per refusal (a flood would be a log flood): counted by the gate, one
        # commands_refused event a second at most (daemon.service.service)
        self._reply_sync(r.ticket, False, reply_body(
            r.ticket.verb, False, self._state, self._state, f"{r.ticket.verb}: {r.reason}",
            r.ticket.request_id, {"refused": r.kind}))

    def _wake(self) -> None:
        if self._command_ready is not None:
            self._command_ready.set()

    # ---- loop side ------------------------------------------------------------------------
    async def next_command(self) -> PendingCommand:
        """The next admitted command, highest priority first (see daemon.service.command_gate); one
        whose expiry passed while it waited is answered "expired" here and skipped."""
        assert self._command_ready is not None
        while True:
            pc = self.gate.pop()
            if pc is None:
                self._command_ready.clear()
                await self._command_ready.wait()
                continue
            why = self.gate.stale(pc)
            if why is None:
                return pc
            await self.reply(pc, False, reply_body(pc.verb, False, self._state, self._state,
                                                   f"{pc.verb}: {why}", pc.request_id,
                                                   {"refused": "expired"}))

    async def reply(self, pc: PendingCommand, ok: bool, body: bytes) -> None:
        """Answer a command (in a worker thread) and release its Query."""
        await asyncio.to_thread(self._reply_sync, pc, ok, body)

    def _reply_sync(self, pc: PendingCommand, ok: bool, body: bytes) -> None:
        q, pc.query = pc.query, None
        if q is None or pc._answered:
            return
        pc._answered = True
        try:
            if ok:
                q.reply(q.key_expr, body, encoding=zenoh.Encoding.APPLICATION_JSON)
            else:
                q.reply_err(body, encoding=zenoh.Encoding.APPLICATION_JSON)
        except Exception:
            log.warning("could not reply to %s", pc.verb, exc_info=True)
        finally:
            q.drop()

    def set_status(self, status: StatusPayload, publish: bool = True) -> None:
        """Remember the latest status (for the queryable) and publish it (DROP: never blocks)."""
        data = dumps(self._named(status))
        self._status_bytes = data
        self._state = status.state
        if publish:
            self._put("status", data)

    def set_plan(self, plan_bytes: bytes | None) -> None:
        self._plan_bytes = plan_bytes

    def publish_telemetry(self, vehicle_id: str, payload: TelemetryPayload) -> None:
        self._put(f"tm/{vehicle_id}", dumps(self._named(payload)))

    def publish_progress(self, payload: ProgressPayload) -> None:
        self._put("progress", dumps(self._named(payload)))

    def publish_event(self, payload: EventPayload) -> None:
        """Queue an event; ``pump_events`` sends it reliably, in order, off the loop (a full
        queue drops the oldest droppable one: daemon.service.event_queue)."""
        self.events.put(dumps(self._named(payload)), payload.kind, payload.level)

    def _named(self, payload: WirePayload) -> dict[str, Any]:
        """Its JSON object naming this session (``daemon_zid``): clients admit only the
        daemon's samples (daemon.ground.daemon_source). Not a signature: the ACL is what stops
        others
        publishing."""
        return {**payload.wire(), "daemon_zid": self.zid}

    def _put(self, name: str, data: bytes) -> None:
        pub = self._pubs.get(name)
        if pub is None:
            return
        try:
            pub.put(data)
        except zenoh.ZError:
            log.debug("put %s failed", name, exc_info=True)

    def events_matched(self) -> bool:
        """Is any subscriber listening to ``events`` right now?"""
        pub = self._pubs.get("events")
        try:
            status: Any = pub.matching_status if pub is not None else False
            # zenoh 1.10 returns a MatchingStatus object (always truthy); the stub says bool
            return bool(getattr(status, "matching", status))
        except zenoh.ZError:
            return False

    async def pump_events(self) -> None:
        """Runs for the daemon's lifetime: sends queued events with BLOCK congestion control."""
        while True:
            data = await self.events.get()
            await asyncio.to_thread(self._put, "events", data)

    async def flush_events(self, timeout_s: float = 2.0) -> None:
        """Send every queued event now (used at shutdown, after ``pump_events`` is cancelled)."""
        deadline = time.monotonic() + timeout_s
        while not self.events.empty() and time.monotonic() < deadline:
            await asyncio.to_thread(self._put, "events", self.events.get_nowait())

    async def set_vehicle_alive(self, vehicle_id: str, alive: bool) -> None:
        s = self._session
        if s is None:
            return
        if alive and vehicle_id not in self._vehicle_tokens:
            tok = await asyncio.to_thread(s.liveliness().declare_token,
                                          self.keys.alive_vehicle(vehicle_id))
            self._vehicle_tokens[vehicle_id] = tok
            log.info("vehicle %s liveliness token declared", vehicle_id)
        elif not alive and vehicle_id in self._vehicle_tokens:
            tok = self._vehicle_tokens.pop(vehicle_id)
            await asyncio.to_thread(tok.undeclare)
            log.info("vehicle %s liveliness token withdrawn", vehicle_id)
