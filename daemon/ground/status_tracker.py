"""``StatusTracker``: what a ground-station client (daemon.ground.client.DaemonClient) sees,
collected for tests, benches and the demo: the latest status, every state seen, events,
liveliness.

The state comes from two keys: the status (put at once, dropped under congestion) and the
``state`` events (reliable, sent in order by a queue of their own), which may arrive in either
order: under load a status of the next state often overtakes the event announcing the one
before. ``StateOrder`` puts both in the daemon's one order, ``state_seq`` (daemon.wire.models,
Ordering), so ``states`` never goes back to an older state: a sample naming a state older than
one already seen is counted in ``stale`` and changes nothing. ``latest`` likewise keeps the
status with the highest ``seq``. A daemon restart (another ``daemon_zid``) starts a new order;
samples of a daemon already replaced are stale. Samples without ``state_seq`` (a daemon older
than the field) are taken in arrival order, as before it existed.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from daemon.wire.models import status_overtaken

if TYPE_CHECKING:
    from daemon.ground.client import DaemonClient


class StateOrder:
    """The newest state seen, in the daemon's order (module docstring). Not thread-safe."""

    def __init__(self) -> None:
        self.zid: str | None = None  # the daemon whose order is followed
        self.state_seq = -1  # the number of the newest state seen (-1: none yet)
        self._replaced: set[str | None] = set()  # daemons a restart replaced

    def is_newer(self, zid: Any, state_seq: Any) -> bool | None:
        """Does a sample of daemon ``zid`` naming state number ``state_seq`` bring a newer
        state (True), the one already seen (None) or an older one (False)? Remembers it."""
        zid = zid if isinstance(zid, str) else None
        if zid in self._replaced:
            return False
        if zid != self.zid:  # the first daemon, or a restarted one: a new order
            if self.zid is not None:
                self._replaced.add(self.zid)
            self.zid, self.state_seq = zid, -1
        if not isinstance(state_seq, int):
            return True  # an older daemon: arrival order
        if state_seq < self.state_seq:
            return False
        if state_seq == self.state_seq:
            return None
        self.state_seq = state_seq
        return True


class StatusTracker:
    """Collects what a client sees: latest status, every state seen, events, liveliness."""

    def __init__(self, client: DaemonClient) -> None:
        self.client = client
        self.latest: dict[str, Any] | None = None
        self.states: list[str] = []
        self.events: list[dict[str, Any]] = []
        self.liveliness: list[tuple[float, str, bool]] = []
        self.stale = 0  # samples naming a state older than one seen (or an older status)
        self._order = StateOrder()
        self._cv = threading.Condition()

    def start(self) -> StatusTracker:
        self.client.subscribe_events(self.on_event)
        self.client.watch_liveliness(self._on_live)
        self.client.watch_status(self.on_status)
        return self

    def _take_state(self, d: dict[str, Any], state: Any) -> bool:
        """Follow ``state`` named by sample ``d`` if it is not older than the newest seen."""
        newer = self._order.is_newer(d.get("daemon_zid"), d.get("state_seq"))
        if newer is False:
            self.stale += 1
            return False
        if newer and isinstance(state, str) and (not self.states or self.states[-1] != state):
            self.states.append(state)
        return True

    def on_status(self, st: dict[str, Any]) -> None:
        """A status sample (the client's callback; public for replaying recorded ones)."""
        with self._cv:
            if status_overtaken(self.latest, st):  # its state is older too
                self.stale += 1
            elif self._take_state(st, st.get("state")):
                self.latest = st
            self._cv.notify_all()

    def on_event(self, ev: dict[str, Any]) -> None:
        """An event sample (the client's callback; public for replaying recorded ones)."""
        with self._cv:
            self.events.append(ev)
            if ev.get("kind") == "state":
                self._take_state(ev, ev.get("data", {}).get("to"))
            self._cv.notify_all()

    def _on_live(self, key: str, alive: bool) -> None:
        with self._cv:
            self.liveliness.append((time.monotonic(), key, alive))
            self._cv.notify_all()

    def notify(self) -> None:
        """Wake every ``wait_for`` to look at its predicate again: something it also reads
        changed outside the tracker (a watched process exited, say). Any thread."""
        with self._cv:
            self._cv.notify_all()

    def wait_for(self, pred: Callable[[StatusTracker], bool], timeout_s: float) -> bool:
        """Until ``pred(self)``, looked at again at every status, event and liveliness change
        (and ``notify``); False after ``timeout_s``."""
        with self._cv:
            return self._cv.wait_for(lambda: pred(self), timeout=timeout_s)

    def wait_state(self, state: str, timeout_s: float) -> bool:
        return self.wait_for(lambda t: state in t.states, timeout_s)
