"""What a ground station knows of a running daemon: ``WatchModel``, filled from zenoh's threads
(status, telemetry, progress, events, liveliness) under a lock, read as one consistent copy by
the terminal view (daemon/ground/watch.py) and by the demo. Every status is parsed with its typed
model (daemon.wire.models.StatusPayload) first: a malformed one is not shown (its error is kept in
``malformed_last`` and counted in ``malformed``)."""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from daemon.wire.models import PayloadError, parse_status, status_overtaken

TERMINAL_STATES = ("LANDED", "ABORTED", "FAILED")
ACTIVE_STATES = ("PREFLIGHT", "TAKEOFF", "EXECUTING", "PAUSED", "RETURNING", "RECOVERING")


def _finite(x: Any) -> float | None:
    ok = isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
    return float(x) if ok else None


def _dict(x: Any) -> dict[str, Any]:
    return x if isinstance(x, dict) else {}


@dataclass(frozen=True)
class SeparationLimits:
    """The separation numbers the daemon says are in force (the status payload's ``safety``
    block, as ``daemon.service.flight_gate.safety_in_force`` publishes it), never a local default.

    d_safe_m: minimum distance between vehicles; pause_below_m: the monitor pauses below
    d_safe + separation_margin_m; plan_d_safe_m: what the loaded plan was planned with (when
    the status says); source: where the numbers come from. None where the status does not say.
    """

    d_safe_m: float | None
    pause_below_m: float | None
    plan_d_safe_m: float | None
    source: str

    @classmethod
    def from_status(cls, status: dict[str, Any] | None) -> SeparationLimits:
        st = status or {}
        safety = _dict(st.get("safety"))
        d_safe = _finite(safety.get("d_safe_m"))
        source = str(safety.get("source") or "status safety")
        if d_safe is None:  # a daemon without the safety block: its top-level d_safe_m
            d_safe = _finite(st.get("d_safe_m"))
            source = "status d_safe_m" if d_safe is not None else "not in the status"
        margin = _finite(safety.get("separation_margin_m"))
        pause = None if d_safe is None or margin is None else d_safe + margin
        planned = _dict(_dict(st.get("plan")).get("planned_safety"))
        return cls(d_safe, pause, _finite(planned.get("d_safe_m")), source)

    def style(self, sep_m: float) -> str:
        """red below d_safe, yellow below the monitor's pause threshold, else green; no colour
        when the status gives no d_safe."""
        if self.d_safe_m is None:
            return ""
        if sep_m < self.d_safe_m:
            return "bold red"
        if self.pause_below_m is not None and sep_m < self.pause_below_m:
            return "yellow"
        return "green"


@dataclass
class WatchModel:
    """What the view knows; every ``on_*`` may be called from any thread."""

    fleet_id: str
    endpoint: str = ""
    stale_s: float = 2.0
    max_events: int = 8
    clock: Callable[[], float] = time.monotonic
    status: dict[str, Any] | None = None
    status_rx_s: float | None = None
    telemetry: dict[str, tuple[dict[str, Any], float]] = field(default_factory=dict)
    progress: dict[str, Any] | None = None
    events: deque[dict[str, Any]] = field(default_factory=deque)
    daemon_alive: bool | None = None
    daemon_change_s: float | None = None
    daemon_losses: int = 0
    vehicles_alive: set[str] = field(default_factory=set)
    states_seen: list[str] = field(default_factory=list)
    min_sep_seen_m: float = math.inf
    need_status: bool = False
    foreign_samples: int = 0  # dropped by the client: sent by another session than the daemon
    foreign_last: dict[str, Any] | None = None
    malformed: int = 0  # statuses not shown: not a well-formed reconfleet.status/1
    malformed_last: str | None = None
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)
    _cv: threading.Condition = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._cv = threading.Condition(self._lock)
        self.events = deque(maxlen=self.max_events)

    # ---- inputs (zenoh threads) -----------------------------------------------------------
    def on_status(self, st: dict[str, Any]) -> None:
        try:
            parse_status(st)
        except PayloadError as err:
            with self._cv:
                self.malformed += 1
                self.malformed_last = str(err)
            return
        with self._cv:
            if status_overtaken(self.status, st):
                return  # an older one overtaken (query reply vs subscription)
            self.status = st
            self.status_rx_s = self.clock()
            s = st.get("state")
            if isinstance(s, str) and (not self.states_seen or self.states_seen[-1] != s):
                self.states_seen.append(s)
            self._cv.notify_all()

    def on_telemetry(self, vehicle_id: str, tm: dict[str, Any]) -> None:
        with self._cv:
            self.telemetry[vehicle_id] = (tm, self.clock())
            d, _ = self._separation_locked()
            if d is not None:
                self.min_sep_seen_m = min(self.min_sep_seen_m, d)
            self._cv.notify_all()

    def on_progress(self, p: dict[str, Any]) -> None:
        with self._cv:
            self.progress = p
            self._cv.notify_all()

    def on_event(self, ev: dict[str, Any]) -> None:
        with self._cv:
            self.events.append(ev)
            self._cv.notify_all()

    def on_foreign(self, d: dict[str, Any]) -> None:
        """A sample the client dropped because another session than the daemon sent it."""
        with self._cv:
            self.foreign_samples += 1
            self.foreign_last = d
            self._cv.notify_all()

    def on_liveliness(self, key: str, alive: bool) -> None:
        with self._cv:
            if key.endswith("/alive/daemon"):
                if alive != self.daemon_alive:
                    if self.daemon_alive and not alive:
                        self.daemon_losses += 1
                    self.daemon_alive = alive
                    self.daemon_change_s = self.clock()
                    if alive:
                        self.need_status = True
            elif "/alive/vehicles/" in key:
                vid = key.rsplit("/", 1)[-1]
                (self.vehicles_alive.add if alive else self.vehicles_alive.discard)(vid)
            self._cv.notify_all()

    # ---- reads ----------------------------------------------------------------------------
    def _separation_locked(self) -> tuple[float | None, tuple[str, str] | None]:
        now = self.clock()
        pts = []
        for vid, (tm, rx) in self.telemetry.items():
            p = tm.get("pos_enu_m")
            if now - rx > self.stale_s or not tm.get("in_air") or not isinstance(p, list) \
                    or len(p) < 3 or any(not isinstance(x, int | float) for x in p[:3]):
                continue
            pts.append((vid, p))
        best: float | None = None
        pair: tuple[str, str] | None = None
        for i in range(len(pts)):
            for j in range(i + 1, len(pts)):
                d = math.dist(pts[i][1][:3], pts[j][1][:3])
                if best is None or d < best:
                    best, pair = d, (pts[i][0], pts[j][0])
        return best, pair

    def separation_now(self) -> tuple[float | None, tuple[str, str] | None]:
        with self._lock:
            return self._separation_locked()

    def copy(self) -> dict[str, Any]:
        """One consistent view of everything, for rendering."""
        with self._lock:
            sep, pair = self._separation_locked()
            return {
                "fleet_id": self.fleet_id, "endpoint": self.endpoint, "now": self.clock(),
                "status": dict(self.status) if self.status else None,
                "status_rx_s": self.status_rx_s,
                "telemetry": {k: (dict(v[0]), v[1]) for k, v in self.telemetry.items()},
                "progress": dict(self.progress) if self.progress else None,
                "events": list(self.events), "daemon_alive": self.daemon_alive,
                "daemon_change_s": self.daemon_change_s, "daemon_losses": self.daemon_losses,
                "vehicles_alive": set(self.vehicles_alive), "sep_now": sep, "sep_pair": pair,
                "min_sep_seen_m": self.min_sep_seen_m, "stale_s": self.stale_s,
                "foreign_samples": self.foreign_samples,
                "foreign_last": dict(self.foreign_last) if self.foreign_last else None,
            }

    @property
    def state(self) -> str | None:
        with self._lock:
            return (self.status or {}).get("state")

    def wait_for(self, pred: Callable[[WatchModel], bool], timeout_s: float) -> bool:
        with self._cv:
            return self._cv.wait_for(lambda: pred(self), timeout=timeout_s)

    def take_need_status(self) -> bool:
        with self._lock:
            need, self.need_status = self.need_status, False
            return need


# ---- rendering ----------------------------------------------------------------------------
