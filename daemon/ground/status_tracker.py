"""``StatusTracker``: what a ground-station client (daemon.ground.client.DaemonClient) sees,
collected
for tests, benches and the demo: the latest status, every state seen, events, liveliness."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from daemon.ground.client import DaemonClient


class StatusTracker:
    """Collects what a client sees: latest status, every state seen, events, liveliness."""

    def __init__(self, client: DaemonClient) -> None:
        self.client = client
        self.latest: dict[str, Any] | None = None
        self.states: list[str] = []
        self.events: list[dict[str, Any]] = []
        self.liveliness: list[tuple[float, str, bool]] = []
        self._cv = threading.Condition()

    def start(self) -> StatusTracker:
        self.client.subscribe_events(self._on_event)
        self.client.watch_liveliness(self._on_live)
        self.client.watch_status(self._on_status)
        return self

    def _on_status(self, st: dict[str, Any]) -> None:
        with self._cv:
            self.latest = st
            state = st.get("state")
            if isinstance(state, str) and (not self.states or self.states[-1] != state):
                self.states.append(state)
            self._cv.notify_all()

    def _on_event(self, ev: dict[str, Any]) -> None:
        with self._cv:
            self.events.append(ev)
            if ev.get("kind") == "state":
                to = ev.get("data", {}).get("to")
                if isinstance(to, str) and (not self.states or self.states[-1] != to):
                    self.states.append(to)
            self._cv.notify_all()

    def _on_live(self, key: str, alive: bool) -> None:
        with self._cv:
            self.liveliness.append((time.monotonic(), key, alive))
            self._cv.notify_all()

    def wait_for(self, pred: Callable[[StatusTracker], bool], timeout_s: float) -> bool:
        with self._cv:
            return self._cv.wait_for(lambda: pred(self), timeout=timeout_s)

    def wait_state(self, state: str, timeout_s: float) -> bool:
        return self.wait_for(lambda t: state in t.states, timeout_s)
