"""Waits on a running daemon, from the ground side of the daemon tests: a client, the daemon's
start-up, the first steps of a flight, what its subscriptions deliver, its liveliness tokens.

Every wait ends on an event: a publication the tracker (daemon.ground.status_tracker.
StatusTracker) or an ``Arrivals`` receives, a zenoh matching status, a liveliness PUT or DELETE,
the daemon process's exit (process_helpers.ExitWatch: a wait on the daemon fails at once when
it dies). Their timeouts are hang guards only.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

from process_helpers import DaemonProcess, ExitWatch

#: hang guard of a daemon's start-up (interpreter, imports, zenoh, MAVSDK links): only a guard,
#: ``wait_daemon_up`` returns on the daemon's liveliness token and first status. Start-up took
#: over 30 s on the 2-core machine with two busy loops beside the suite.
DAEMON_UP_GUARD_S = 180.0
#: hang guards of the steps of a daemon flight (events end the waits: these only bound a hang)
PLAN_GUARD_S = 180.0
TAKEOFF_GUARD_S = 240.0
COMMAND_GUARD_S = 60.0
#: the liveliness keys of the daemon and of its vehicles (daemon.wire.zenoh_keys.KeySpace)
DAEMON_TOKEN = "/alive/daemon"
VEHICLE_TOKENS = "/alive/vehicles/"


def client_for(port: int) -> Any:
    """An open daemon.ground.client.DaemonClient of fleet "test" on the daemon's zenoh port."""
    from daemon.ground import DaemonClient

    return DaemonClient("test", [f"tcp/127.0.0.1:{port}"]).open()


def mission_time_s(tr: Any) -> float:
    """The mission time of the latest status sample tracker ``tr`` holds (0 before any)."""
    return float((tr.latest or {}).get("mission_time_s") or 0.0)


def live_tokens(tr: Any, part: str, since_s: float = -float("inf")) -> set[str]:
    """The liveliness keys containing ``part`` whose latest sample tracker ``tr`` saw (at or
    after ``time.monotonic()`` = ``since_s``) is a PUT: the tokens alive, as their PUT and
    DELETE events say (no query)."""
    last: dict[str, bool] = {}
    for t_s, key, alive in tr.liveliness:
        if part in key and t_s >= since_s:
            last[key] = alive
    return {key for key, alive in last.items() if alive}


def vehicles_alive(tr: Any) -> set[str]:
    """The ids of the vehicles whose liveliness token is alive (``live_tokens``)."""
    return {key.rsplit("/", 1)[1] for key in live_tokens(tr, VEHICLE_TOKENS)}


def daemon_gone(tr: Any) -> bool:
    """Has tracker ``tr`` seen the DELETE of a daemon's liveliness token?"""
    return any(key.endswith(DAEMON_TOKEN) and not alive for _, key, alive in tr.liveliness)


@contextlib.contextmanager
def _matched(entity: Any) -> Iterator[threading.Event]:
    """An Event set once zenoh's matching status of ``entity`` (a querier or a publisher) says
    something matches it (a listener: an event of the routing, not a retry)."""
    matched = threading.Event()
    listener = entity.declare_matching_listener(
        lambda status: matched.set() if status.matching else None)
    try:
        if entity.matching_status.matching:
            matched.set()
        yield matched
    finally:
        listener.undeclare()


@contextlib.contextmanager
def queryable_matched(session: Any, key: str) -> Iterator[threading.Event]:
    """An Event set once a queryable on ``key`` is reachable from ``session``."""
    querier = session.declare_querier(key)
    try:
        with _matched(querier) as matched:
            yield matched
    finally:
        querier.undeclare()


@contextlib.contextmanager
def subscriber_matched(session: Any, key: str) -> Iterator[tuple[Any, threading.Event]]:
    """A publisher of ``session`` on ``key`` and an Event set once a subscriber is reachable
    from it (then what it puts reaches that subscriber)."""
    publisher = session.declare_publisher(key)
    try:
        with _matched(publisher) as matched:
            yield publisher, matched
    finally:
        publisher.undeclare()


def status_once_matched(c: Any, guard_s: float) -> dict[str, Any] | None:
    """The status that client ``c`` gets from the daemon (or a session playing it) once its
    status queryable is reachable: zenoh's matching event, then one query (not a retried
    query). None if nothing matched or answered within the hang guard ``guard_s``."""
    with queryable_matched(c.session, c.keys.status) as matched:
        if not matched.wait(guard_s):
            return None
    st: dict[str, Any] | None = c.status(guard_s)
    return st


def wait_event_or_exit(ev: threading.Event, d: DaemonProcess, what: str,
                       timeout_s: float = DAEMON_UP_GUARD_S) -> None:
    """Wait for ``ev`` (set by a zenoh event); fail at once, with the daemon's log, if ``d``
    exits first (its exit sets ``ev`` too). ``timeout_s`` is a hang guard."""
    with ExitWatch(d.pid, ev.set) as ex:
        ok = ev.wait(timeout_s)
        assert not ex.exited.is_set(), \
            f"the daemon exited ({d.wait(0)}) before {what}:\n" + d.output()[-3000:]
    assert ok, f"no {what} in {timeout_s} s:\n" + d.output()[-3000:]


def wait_daemon_up(tr: Any, d: DaemonProcess, timeout_s: float = DAEMON_UP_GUARD_S) -> None:
    """Wait until the client of ``tr`` (a started daemon.ground.status_tracker.StatusTracker)
    sees the liveliness token (``.../alive/daemon``) that ``d`` declared (one put after ``d``
    started: a restarted daemon's, not its predecessor's), its status queryable matches, the
    daemon answers a status query and a published status arrived. Events, not a deadline:
    ``timeout_s`` is a hang guard. Fails at once, with the daemon's log, if ``d`` exits first."""
    end = time.monotonic() + timeout_s

    def left() -> float:
        return max(0.0, end - time.monotonic())

    with ExitWatch(d.pid, tr.notify) as ex:
        def check(ok: bool, what: str) -> None:
            assert not ex.exited.is_set(), \
                f"the daemon exited ({d.wait(0)}) before {what}:\n" + d.output()[-3000:]
            assert ok, f"daemon did not come up in {timeout_s} s (no {what}):\n" + \
                d.output()[-3000:]

        def until(pred: Callable[[Any], bool], what: str) -> None:
            check(tr.wait_for(lambda t: pred(t) or ex.exited.is_set(), left()), what)

        until(lambda t: bool(live_tokens(t, DAEMON_TOKEN, d.started_s)), "liveliness token")
        # the route to the daemon's status queryable: zenoh's matching event, then one query
        with queryable_matched(tr.client.session, tr.client.keys.status) as matched:
            ex.add(matched.set)
            check(matched.wait(left()), "match of its status queryable")
        st = tr.client.status(max(1.0, left()))
        check(st is not None, "answer to a status query (its queryable matched)")
        # and a published status sample: the tracker has seen the state the daemon is in (IDLE)
        until(lambda t: t.latest is not None, "published status")


def start_flying(c: Any, tr: Any, d: DaemonProcess, plan: dict[str, Any] | None = None,
                 timeout_s: float = TAKEOFF_GUARD_S) -> None:
    """Once daemon ``d`` is up (seen by client ``c`` and its started StatusTracker ``tr``): plan
    (``plan``: the ``plan`` command's payload, default four quick rounds), start, and wait until
    the mission executes."""
    wait_daemon_up(tr, d)
    r = c.command("plan", plan or {"params": {"search": {"max_rounds": 4}},
                                   "request_id": "plan-1"})
    assert r.ok, r
    assert tr.wait_state("PLANNED", PLAN_GUARD_S), (tr.states, d.output()[-2000:])
    r = c.command("start", timeout_s=COMMAND_GUARD_S)  # replied after the plan check
    assert r.ok and r.state == "PREFLIGHT", r
    assert tr.wait_state("EXECUTING", timeout_s), (tr.states, tr.latest, d.output()[-3000:])


class Arrivals:
    """What a client's subscription delivers (pass ``append`` as its callback), and a wait on
    it woken by every arrival (not a poll)."""

    def __init__(self) -> None:
        self.items: list[Any] = []
        self._cv = threading.Condition()

    def append(self, item: Any) -> None:
        with self._cv:
            self.items.append(item)
            self._cv.notify_all()

    def snapshot(self) -> list[Any]:
        with self._cv:
            return list(self.items)

    def wait(self, pred: Any, timeout_s: float) -> bool:
        """Until ``pred()`` (re-checked at every arrival); False after ``timeout_s``."""
        with self._cv:
            return self._cv.wait_for(pred, timeout_s)
