"""Which zenoh session speaks for the fleet, as a ground-station client sees it.

Every payload the daemon publishes (``status``, ``vehicles/<id>/telemetry``,
``mission/progress``, ``events``) names the daemon's zenoh session in ``daemon_zid``. A client
learns that session from the one that answers its ``status`` query (``Reply.replier_id``, set by
zenoh, not by the payload) and then admits only samples naming it:

- the learned session: admitted at once;
- nothing learned yet, or another session: held back (up to ``max_pending`` samples, in arrival
  order) and the daemon is asked who it is (non-blocking, one query in flight, at most one every
  ``min_check_interval_s`` unless a session not asked about yet appears). When it answers, the
  held samples naming it (the daemon's, or a restarted daemon's) are handed on in order; the
  others are foreign: dropped, counted, logged and reported to ``on_foreign``. Without an answer
  they stay held for the next check (bounded: beyond ``max_pending`` a sample is dropped).

Delivery is serialised by one lock, so held samples never overtake or are overtaken by later
ones. What this is worth: with the daemon's ACL (``zenoh.security``) nobody else can publish or
answer on the fleet's keys, and this check never fires; without it (the loopback dev config)
it catches a second daemon on the same fleet id or a careless fake, not a forger who copies
the daemon's ``daemon_zid`` (docs/zenoh-keyspace.md, "What is guaranteed").
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import zenoh

log = logging.getLogger(__name__)

Deliver = Callable[[dict[str, Any]], None]
# issue a non-blocking status query: (on_reply, on_done) -> None
StatusQuery = Callable[[Callable[[zenoh.Reply], None], Callable[[], None]], None]


def status_of_reply(r: zenoh.Reply) -> tuple[str | None, dict[str, Any] | None]:
    """(session that sent it, its status if it names that session as the daemon)."""
    if r.ok is None:
        return None, None
    rid = r.replier_id
    zid = str(rid.zid) if rid is not None else None
    try:
        st = json.loads(r.ok.payload.to_bytes())
    except (ValueError, UnicodeDecodeError):
        return zid, None
    if not isinstance(st, dict) or zid is None or st.get("daemon_zid") != zid:
        log.warning("status reply from session %s names daemon %s: ignored", zid,
                    st.get("daemon_zid") if isinstance(st, dict) else None)
        return zid, None
    return zid, st


class DaemonSource:
    """The daemon's session as learned from its status replies; admits samples naming it."""

    def __init__(self, query: StatusQuery, max_pending: int = 256,
                 min_check_interval_s: float = 0.2,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._query = query
        self._max_pending = max_pending
        self._min_check_s = min_check_interval_s
        self._clock = clock
        self._lock = threading.Lock()  # guards the fields below
        self._deliver_lock = threading.RLock()  # one delivery at a time, in order
        self._zid: str | None = None
        self._pending: list[tuple[str | None, Deliver, dict[str, Any]]] = []
        self._checking = False
        self._candidate: str | None = None
        self._last_check_s = -float("inf")
        self._checked_zids: set[str | None] = set()
        self.foreign = 0  # samples dropped because another session sent them
        self.on_foreign: Callable[[dict[str, Any]], None] | None = None

    @property
    def zid(self) -> str | None:
        return self._zid

    def learn(self, r: zenoh.Reply) -> dict[str, Any] | None:
        """The status of a ``status`` reply the daemon itself sent (its session is learned,
        the samples held back that name it are handed on)."""
        zid, st = status_of_reply(r)
        if st is not None and zid is not None:
            self._trust_and_release(zid)
        return st

    def learn_from(self, replies: list[zenoh.Reply]) -> dict[str, Any] | None:
        """``learn`` from the replies of one ``status`` query: the trusted session's reply if
        it is among them, else the first valid one (several sessions answering is logged)."""
        valid = [(zid, st, r) for r in replies for zid, st in [status_of_reply(r)]
                 if st is not None]
        if len({zid for zid, _, _ in valid}) > 1:
            log.warning("several sessions answer status as the daemon: %s (only possible "
                        "without the ACL of zenoh.security)", sorted({z for z, _, _ in valid
                                                                      if z is not None}))
        for zid, _, r in valid:
            if zid == self._zid:
                return self.learn(r)
        return self.learn(valid[0][2]) if valid else None

    def _trust_and_release(self, zid: str) -> list[tuple[str | None, Deliver, dict[str, Any]]]:
        """Trust ``zid`` and hand on the held samples naming it, in order; returns the others
        (still held). Under the delivery lock: no sample naming the trusted session is ever
        held while later ones pass."""
        with self._deliver_lock:
            with self._lock:
                old, self._zid = self._zid, zid
                mine = [p for p in self._pending if p[0] == zid]
                others = [p for p in self._pending if p[0] != zid]
                self._pending = others
                if old != zid:
                    self._checked_zids.clear()
            if old != zid:
                log.info("the daemon is zenoh session %s%s", zid,
                         f" (was {old})" if old is not None else "")
            for _, deliver, d in mine:
                try:
                    deliver(d)
                except Exception:
                    log.exception("delivery of a held sample failed")
        return others

    def admit(self, d: dict[str, Any], deliver: Deliver) -> None:
        """Hand ``d`` to ``deliver`` if the daemon sent it (now, or once that is confirmed)."""
        zid = d.get("daemon_zid")
        zid = zid if isinstance(zid, str) else None
        with self._deliver_lock:
            with self._lock:
                trusted = self._zid
                ok = trusted is not None and zid == trusted
                held = force = False
                if not ok:
                    force = zid not in self._checked_zids
                    if len(self._pending) < self._max_pending:
                        self._pending.append((zid, deliver, d))
                        held = True
                waiting = bool(self._pending)
            if ok:
                deliver(d)
            elif not held:
                self._drop(d)  # the held-back list is full
        if waiting:
            self._check(force)

    def _drop(self, d: dict[str, Any]) -> None:
        with self._lock:
            self.foreign += 1
            n = self.foreign
        if n == 1 or n % 100 == 0:
            log.warning("foreign %s sample (daemon_zid %s, the daemon is %s) dropped (%d so far)",
                        d.get("schema"), d.get("daemon_zid"), self._zid, n)
        cb = self.on_foreign
        if cb is not None:
            try:
                cb(d)
            except Exception:
                log.exception("on_foreign callback failed")

    def _check(self, force: bool) -> None:
        """Ask the daemon who it is (non-blocking); settle the held samples when answered."""
        with self._lock:
            now = self._clock()
            if self._checking or (not force and now - self._last_check_s < self._min_check_s):
                return
            self._checking = True
            self._candidate = None
            self._last_check_s = now
            self._checked_zids.update(z for z, _, _ in self._pending)

        def on_reply(r: zenoh.Reply) -> None:
            try:
                zid, st = status_of_reply(r)
                if st is not None:
                    with self._lock:  # the trusted session wins over any other answer
                        if self._candidate is None or zid == self._zid:
                            self._candidate = zid
            except Exception:
                log.exception("status check reply failed")

        def on_done() -> None:
            try:
                self._settle()
            except Exception:
                log.exception("status check failed")

        try:
            self._query(on_reply, on_done)
        except Exception:  # a closing session: held samples are settled, the next one retries
            log.debug("status check could not be sent", exc_info=True)
            on_done()

    def _settle(self) -> None:
        """After a status query: with an answer, hand on the held samples of the daemon and
        drop the others; without one (the daemon's queryable not known yet, or no daemon),
        keep holding them for the next check."""
        with self._deliver_lock:
            with self._lock:
                self._checking = False
                candidate = self._candidate
            if candidate is None:
                return
            others = self._trust_and_release(candidate)
            with self._lock:  # nothing was added meanwhile: admit holds the delivery lock too
                self._pending = []
            for _, _, d in others:
                self._drop(d)
