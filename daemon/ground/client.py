"""A small ground-station client of the daemon (used by ``watch``/``cmd``, tests and benches).

Synchronous and thread-safe: callbacks run on zenoh's threads (exceptions are caught and logged);
``command`` blocks the calling thread up to its timeout, so call it through
``asyncio.to_thread`` from async code.

What a client must do to see the current status at once when it joins late: subscribe to
``status`` first, then query ``status`` (``DaemonClient.status()``): the daemon's status queryable
answers immediately with the latest status, and the subscription carries every later one.
``watch_status`` does both.

Security: when the daemon requires authentication use ``mode="client"``, ``user``/``password``
and (with TLS) ``root_ca`` and ``tls/...`` endpoints. A wrong password makes ``open`` fail
(``DaemonUnreachable``). A command the ACL forbids (a viewer's) is dropped silently by zenoh: the
reply has ``replied=False`` and the error "no reply (daemon absent or not authorised)".

Sources: every status, telemetry, progress and event payload names the daemon's session
(``daemon_zid``); the client learns that session from the one that answers its ``status`` query
and hands on only samples naming it (``daemon.ground.daemon_source``: a restarted daemon is
confirmed by
its answer, anything else is foreign: dropped, counted in ``foreign_samples``, logged). With the
daemon's ACL (``zenoh.security``) only the daemon can publish or answer on the fleet's keys;
without it this catches a second daemon or a careless fake, not a forger
(docs/zenoh-keyspace.md says what is guaranteed where).

Payloads: every status, telemetry, progress, event and reply is parsed with its typed model
(daemon.wire.models) before anyone sees it. A malformed one (wrong schema, a missing or wrongly
typed
field) is dropped with a warning naming the problem and counted in ``malformed_samples``; a
malformed command reply becomes a ``CommandReply`` with ``ok=False`` and that error. The
callbacks get the validated JSON object; ``CommandReply.reply`` and ``status_model()`` give
the typed models.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import zenoh

from daemon.config import DEFAULT_ZENOH_ENDPOINT, ZenohConfig
from daemon.errors import DaemonError
from daemon.ground.daemon_source import DaemonSource
from daemon.service.security import client_auth_entries
from daemon.wire.models import (
    EventPayload,
    PayloadError,
    ProgressPayload,
    ReplyPayload,
    StatusPayload,
    TelemetryPayload,
    WirePayload,
    parse,
    parse_reply,
    parse_status,
)
from daemon.wire.zenoh_keys import KeySpace, session_config

__all__ = ["NO_REPLY", "CommandReply", "DaemonClient", "DaemonUnreachable"]

log = logging.getLogger(__name__)

NO_REPLY = "no reply (daemon absent or not authorised)"
DEFAULT_TTL_S = 3.0  # a command's expiry after sending, unless the caller names one


class DaemonUnreachable(DaemonError):
    """The client's zenoh session could not be opened (no daemon, wrong password, TLS)."""


@dataclass(frozen=True)
class CommandReply:
    verb: str
    ok: bool
    error: str | None
    state: str | None
    state_before: str | None = None
    data: dict[str, Any] = field(default_factory=dict)
    replied: bool = True
    rtt_s: float = 0.0
    raw: dict[str, Any] = field(default_factory=dict)
    reply: ReplyPayload | None = None  # the daemon's reply, typed (None: no reply)


def _decode(payload: zenoh.ZBytes) -> dict[str, Any]:
    try:
        obj = json.loads(payload.to_bytes())
    except (ValueError, UnicodeDecodeError):
        return {"error": "undecodable reply"}
    return obj if isinstance(obj, dict) else {"error": "reply is not an object"}


def _safe(cb: Callable[..., None], what: str) -> Callable[..., None]:
    def run(*args: Any) -> None:
        try:
            cb(*args)
        except Exception:
            log.exception("client %s callback failed", what)
    return run


class DaemonClient:
    """One zenoh session towards one fleet's daemon."""

    def __init__(self, fleet_id: str = "default", connect: list[str] | None = None,
                 mode: str = "peer", user: str | None = None, password: str | None = None,
                 root_ca: str | None = None, certificate: str | None = None,
                 private_key: str | None = None, lease_ms: int = 2000) -> None:
        self.keys = KeySpace(fleet_id)
        endpoints = list(connect or [DEFAULT_ZENOH_ENDPOINT])
        self._zc = ZenohConfig(mode=mode, listen=[], connect=endpoints,
                               lease_ms=lease_ms,
                               allow_remote=True)
        self._extra = client_auth_entries(user, password, root_ca, certificate, private_key)
        # reconnect quickly to a daemon that starts later or restarts (zenoh: 1 s doubling to 4 s)
        self._extra["connect/retry"] = {"period_init_ms": 200, "period_max_ms": 1000,
                                        "period_increase_factor": 1.5}
        self._session: zenoh.Session | None = None
        self._decls: list[Any] = []
        self._lock = threading.Lock()
        self._source = DaemonSource(self._status_query)
        self.malformed_samples = 0  # payloads dropped because they were not what they claim

    @classmethod
    def from_config(cls, zc: ZenohConfig, fleet_id: str, **kw: Any) -> DaemonClient:
        """A client for the daemon of a reconfleet config (connects to its listen endpoints)."""
        eps = list(zc.listen) or list(zc.connect)
        return cls(fleet_id, connect=eps, lease_ms=zc.lease_ms, **kw)

    # ---- lifetime -------------------------------------------------------------------------
    def open(self) -> DaemonClient:
        conf = session_config(self._zc, self._extra, listen=False)
        try:
            self._session = zenoh.open(conf)
        except zenoh.ZError as err:
            raise DaemonUnreachable(
                f"cannot open a zenoh session to {self._zc.connect} ({self._zc.mode} mode): "
                f"{str(err).split(' at ')[0]}") from err
        return self

    def close(self) -> None:
        s, self._session = self._session, None
        with self._lock:
            decls, self._decls = self._decls, []
        for d in decls:
            try:
                d.undeclare()
            except Exception:
                log.debug("undeclare failed", exc_info=True)
        if s is not None:
            s.close()

    def __enter__(self) -> DaemonClient:
        return self.open() if self._session is None else self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def session(self) -> zenoh.Session:
        if self._session is None:
            raise DaemonError("client is not open")
        return self._session

    def connected_peers(self) -> int:
        info = self.session.info
        return len(info.peers_zid()) + len(info.routers_zid())

    # ---- queries --------------------------------------------------------------------------
    @property
    def client_id(self) -> str:
        """Sent with every command (zenoh attachment): the daemon's per-client rate limit."""
        return str(self.session.zid())

    def command(self, verb: str, payload: dict[str, Any] | bytes | None = None,
                timeout_s: float = 5.0, ttl_s: float = DEFAULT_TTL_S) -> CommandReply:
        """Send ``cmd/<verb>`` and wait for the reply (or its absence) up to ``timeout_s``.

        A dict payload gets ``expires_unix`` = now + min(``ttl_s``, ``timeout_s``) unless it has
        one: the daemon drops the command unexecuted after that, so a command this client gave
        up waiting for never runs later. ``bytes`` are sent as they are. Only the daemon's reply
        counts (its session, learned from its ``status`` answer): a reply from any other session
        is dropped (``_daemon_replies``).
        """
        body: bytes
        if isinstance(payload, bytes):
            body = payload
        else:
            obj = dict(payload or {})
            obj.setdefault("expires_unix", round(time.time() + min(ttl_s, timeout_s), 3))
            body = json.dumps(obj).encode()
        t0 = time.monotonic()
        if self.daemon_zid is None:  # learn the daemon's session from its status reply
            self.status(min(2.0, timeout_s))
        replies = list(self.session.get(self.keys.cmd(verb), payload=body, timeout=timeout_s,
                                        encoding=zenoh.Encoding.APPLICATION_JSON,
                                        attachment=self.client_id.encode(),
                                        consolidation=zenoh.ConsolidationMode.NONE))
        rtt = time.monotonic() - t0
        replies = self._daemon_replies(verb, replies)
        for r in replies:
            ok_sample, err = r.ok, r.err
            raw = _decode(ok_sample.payload) if ok_sample is not None else (
                _decode(err.payload) if err is not None else {})
            if not raw.get("schema"):
                # An error from zenoh itself (e.g. a timeout) rather than the daemon's reply.
                return CommandReply(verb, False, str(raw.get("error") or NO_REPLY), None,
                                    replied=False, rtt_s=rtt, raw=raw)
            try:
                rep = parse_reply(raw)
            except PayloadError as perr:
                self._malformed(f"cmd/{verb}", perr)
                return CommandReply(verb, False, str(perr), None, replied=True, rtt_s=rtt,
                                    raw=raw)
            return CommandReply(verb, rep.ok and ok_sample is not None, rep.error, rep.state,
                                rep.state_before, dict(rep.data), True, rtt, raw, rep)
        return CommandReply(verb, False, NO_REPLY, None, replied=False, rtt_s=rtt)

    def _daemon_replies(self, verb: str, replies: list[zenoh.Reply]) -> list[zenoh.Reply]:
        """The replies the daemon's session sent (``replier_id`` is ``daemon_zid``; zenoh's own
        errors, which name no replier, are kept). Others are foreign: dropped, counted in
        ``foreign_samples`` and logged. When only foreign ones came, the daemon's session is
        asked again (a restarted daemon is a new session) before they are judged."""
        def zid_of(r: zenoh.Reply) -> str | None:
            rid = r.replier_id
            return str(rid.zid) if rid is not None else None

        def mine(r: zenoh.Reply) -> bool:
            return (r.ok is None and zid_of(r) is None) or zid_of(r) == self.daemon_zid

        if replies and not any(mine(r) for r in replies):
            self.status(2.0)
        out = [r for r in replies if mine(r)]
        for r in replies:
            if not mine(r):
                self._source.foreign += 1
                log.warning("reply to cmd/%s from session %s, not the daemon (%s): dropped",
                            verb, zid_of(r), self.daemon_zid)
        return out

    def resume(self, pause_id: int | None = None, reason: str | None = None,
               timeout_s: float = 5.0) -> CommandReply:
        """``resume`` the pause ``pause_id`` (default: the one the current status shows)."""
        if pause_id is None:
            st = self.status_model(min(2.0, timeout_s))
            pause_id = None if st is None else st.pause_id
        body: dict[str, Any] = {} if pause_id is None else {"pause_id": pause_id}
        if reason:
            body["reason"] = reason
        return self.command("resume", body, timeout_s)

    def _get_one(self, key: str, timeout_s: float) -> dict[str, Any] | None:
        for r in self.session.get(key, timeout=timeout_s):
            if r.ok is not None:
                return _decode(r.ok.payload)
        return None

    def status(self, timeout_s: float = 2.0) -> dict[str, Any] | None:
        """The daemon's current status, at once (None: no daemon answered, or its status was
        malformed: logged and counted in ``malformed_samples``).

        Only a reply whose ``daemon_zid`` is the session that sent it counts; that session
        becomes the daemon this client trusts (``daemon_zid``). If several sessions answer (two
        daemons on one fleet id, possible only without the ACL), the one already trusted wins.
        """
        st = self._source.learn_from(list(self.session.get(self.keys.status,
                                                           timeout=timeout_s)))
        if st is None:
            return None
        try:
            parse_status(st)
        except PayloadError as err:
            self._malformed(self.keys.status, err)
            return None
        return st

    def status_model(self, timeout_s: float = 2.0) -> StatusPayload | None:
        """``status()`` as the typed ``StatusPayload``."""
        st = self.status(timeout_s)
        return None if st is None else parse_status(st)

    def _malformed(self, key: str, err: PayloadError) -> None:
        self.malformed_samples += 1
        log.warning("%s: %s: dropped", key, err)

    @property
    def daemon_zid(self) -> str | None:
        """The zenoh id of the daemon's session, once it has answered a ``status`` query."""
        return self._source.zid

    @property
    def foreign_samples(self) -> int:
        """Samples on the fleet's keys dropped because another session sent them."""
        return self._source.foreign

    def on_foreign(self, cb: Callable[[dict[str, Any]], None] | None) -> None:
        """Call ``cb(payload)`` (on a zenoh thread) for every foreign sample dropped."""
        self._source.on_foreign = cb

    def _status_query(self, on_reply: Callable[[zenoh.Reply], None],
                      on_done: Callable[[], None]) -> None:
        """A non-blocking ``status`` query (safe on a zenoh thread), for ``DaemonSource``."""
        self.session.get(self.keys.status, zenoh.handlers.Callback(on_reply, on_done),
                         timeout=2.0)

    def plan(self, timeout_s: float = 5.0) -> dict[str, Any] | None:
        """The current plan file (None: no plan, or no daemon)."""
        return self._get_one(self.keys.plan, timeout_s)

    def daemon_alive(self, timeout_s: float = 2.0) -> bool:
        """Is the daemon's liveliness token present?"""
        replies = self.session.liveliness().get(self.keys.alive_daemon, timeout=timeout_s)
        return any(r.ok is not None for r in replies)

    def vehicles_alive(self, timeout_s: float = 2.0) -> list[str]:
        prefix = self.keys.alive_vehicle("")
        out = []
        for r in self.session.liveliness().get(self.keys.alive_vehicle("*"), timeout=timeout_s):
            if r.ok is not None:
                out.append(str(r.ok.key_expr)[len(prefix):])
        return sorted(out)

    # ---- subscriptions --------------------------------------------------------------------
    def _subscribe(self, key: str, model: type[WirePayload],
                   cb: Callable[[str, dict[str, Any]], None]) -> None:
        """Subscribe to a key the daemon publishes: only samples it sent (foreign ones are
        counted in ``foreign_samples``) that are well-formed (``model``) are handed to ``cb``."""
        safe = _safe(cb, key)

        def deliver(k: str, d: dict[str, Any]) -> None:
            try:
                parse(model, d)
            except PayloadError as err:
                self._malformed(k, err)
                return
            safe(k, d)

        def on_sample(sample: zenoh.Sample) -> None:
            k = str(sample.key_expr)
            self._source.admit(_decode(sample.payload), lambda d: deliver(k, d))

        sub = self.session.declare_subscriber(key, on_sample)
        with self._lock:
            self._decls.append(sub)

    def subscribe_status(self, cb: Callable[[dict[str, Any]], None]) -> None:
        """``cb(status)`` for every status the daemon publishes (foreign ones are dropped)."""
        self._subscribe(self.keys.status, StatusPayload, lambda _k, d: cb(d))

    def watch_status(self, cb: Callable[[dict[str, Any]], None],
                     timeout_s: float = 2.0) -> dict[str, Any] | None:
        """Subscribe to status, then fetch the current one at once (passed to ``cb`` too)."""
        self.subscribe_status(cb)
        current = self.status(timeout_s)
        if current is not None:
            _safe(cb, "status")(current)
        return current

    def subscribe_telemetry(self, cb: Callable[[str, dict[str, Any]], None],
                            vehicle_id: str = "*") -> None:
        """``cb(vehicle_id, telemetry)`` for one vehicle or all (``*``)."""
        prefix = self.keys.root + "/vehicles/"

        def on_tm(key: str, d: dict[str, Any]) -> None:
            cb(key[len(prefix):].split("/", 1)[0], d)

        self._subscribe(self.keys.telemetry(vehicle_id), TelemetryPayload, on_tm)

    def subscribe_events(self, cb: Callable[[dict[str, Any]], None]) -> None:
        self._subscribe(self.keys.events, EventPayload, lambda _k, d: cb(d))

    def subscribe_progress(self, cb: Callable[[dict[str, Any]], None]) -> None:
        self._subscribe(self.keys.progress, ProgressPayload, lambda _k, d: cb(d))

    def watch_liveliness(self, cb: Callable[[str, bool], None]) -> None:
        """``cb(key, alive)`` for the daemon's and the vehicles' tokens (present ones first)."""
        safe = _safe(cb, "liveliness")

        def on_live(sample: zenoh.Sample) -> None:
            safe(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

        sub = self.session.liveliness().declare_subscriber(self.keys.alive_all, on_live,
                                                           history=True)
        with self._lock:
            self._decls.append(sub)

