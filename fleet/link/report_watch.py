"""What a vehicle's link heard from its system id, kept raw for the single-autopilot guard
(fleet.safety.single_autopilot): every report of the stamped streams (``STAMPED``: the
autopilot's boot time and, for GLOBAL_POSITION_INT, its position) and every HEARTBEAT, in
arrival order, while the watch is on (``start`` .. ``stop``).

MAVSDK merges every sender with one system id into one system and hands on neither the
sender's address nor the MAVLink sequence number, so two autopilots with one system id on one
link are one stream of reports to it; what is left to tell them apart is what the reports say
(boot times, positions) and how many heartbeats come. The link feeds the watch from its own
thread (MAVSDK's, for ``fleet.link.vehicle.Vehicle``): ``add_report`` and ``add_heartbeat`` only
append to bounded deques; the guard reads a copy (``reports``) on the event loop.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import TypeVar

#: the MAVLink messages watched and the one with a position (fleet.link.vehicle subscribes
#: them): ATTITUDE is always sent (PX4 100 Hz, with or without GPS), GLOBAL_POSITION_INT only
#: with a global position (the rate the link asks, FlightTolerances.global_position_rate_hz)
STAMPED = ("ATTITUDE", "GLOBAL_POSITION_INT")
POSITION_STREAM = "GLOBAL_POSITION_INT"
REPORTS_KEEP = 4096  # per stream: 40 s of PX4's 100 Hz ATTITUDE
T = TypeVar("T")


@dataclass(frozen=True)
class Report:
    """One report as it arrived: ``t_s`` on the link's clock, ``boot_s`` the autopilot's own
    time since boot (MAVLink ``time_boot_ms``), ``lla`` lat_deg, lon_deg, alt_m or None."""

    t_s: float
    boot_s: float
    lla: tuple[float, float, float] | None = None


class ReportWatch:
    """The raw reports of one vehicle's system id while on (see the module docstring)."""

    def __init__(self, keep: int = REPORTS_KEEP) -> None:
        self._keep = keep
        self._streams: dict[str, deque[Report]] = {}
        self._heartbeats: deque[float] = deque(maxlen=keep)
        self.started_s = math.nan  # NaN: off
        self.active = False

    def start(self, now_s: float, streams: tuple[str, ...] = STAMPED) -> None:
        """Forget what was heard and watch ``streams`` (of ``STAMPED``) from ``now_s`` on."""
        self._streams = {name: deque(maxlen=self._keep) for name in streams}
        self._heartbeats = deque(maxlen=self._keep)
        self.started_s = now_s
        self.active = True

    def stop(self) -> None:
        """Stop recording (what was heard is kept until the next ``start``)."""
        self.active = False

    def add_report(self, stream: str, report: Report) -> None:
        if self.active:
            q = self._streams.get(stream)
            if q is not None:
                q.append(report)

    def add_heartbeat(self, t_s: float) -> None:
        if self.active:
            self._heartbeats.append(t_s)

    def reports(self, stream: str) -> list[Report]:
        """The reports of ``stream`` heard since ``start``, in arrival order (a copy)."""
        return list(self._streams.get(stream, ()))

    def heartbeats(self) -> list[float]:
        """Arrival times of the system's HEARTBEATs since ``start`` (a copy)."""
        return list(self._heartbeats)

    @property
    def streams(self) -> tuple[str, ...]:
        """The streams watched since the last ``start``."""
        return tuple(self._streams)

    def reports_since(self, stream: str, since_s: float) -> list[Report]:
        """The reports of ``stream`` that arrived at or after ``since_s`` (link clock), in
        arrival order (a copy: the link's thread appends meanwhile)."""
        return _tail(self._streams.get(stream, ()), since_s, lambda r: r.t_s)

    def heartbeats_since(self, since_s: float) -> list[float]:
        """Arrival times of the HEARTBEATs at or after ``since_s``."""
        return _tail(self._heartbeats, since_s, lambda t: t)


def _tail(items: Iterable[T], since_s: float, t_of: Callable[[T], float]) -> list[T]:
    """The items from the first at or after ``since_s`` (arrival order), from the newest back
    over one copy (list() of a deque is one C call: no append from the link's thread inside)."""
    copy = list(items)
    k = len(copy)
    while k > 0 and t_of(copy[k - 1]) >= since_s:
        k -= 1
    return copy[k:]
