"""The single-autopilot guard: before the first arm, refuse to fly when a vehicle's link hears
more than one autopilot with its system id (``fleet.errors.DuplicateAutopilot``).

Why: a duplicated ``MAV_SYS_ID`` (two aircraft left at the default 1), or a ground port that
another ground's autopilots also send to, makes one MAVSDK system out of two autopilots: every
command (arm, takeoff, offboard setpoints) goes to both, and the telemetry the mission watches
is a mix of the two. MAVSDK 4 gives neither the sender's address nor the MAVLink sequence
number, and it discovers one system per id, so the guard reads what the reports say
(fleet.link.report_watch records them raw, in arrival order, over MAVLink-direct):

- boot time going back: ATTITUDE (always sent; PX4 100 Hz) and GLOBAL_POSITION_INT carry the
  autopilot's ``time_boot_ms``, which only grows on one autopilot's link; two autopilots booted
  more than a report period apart interleave two clocks, so a large share of the steps go back
  (one autopilot: none, one at a reboot, a few per thousand from a lossy network's reordering);
- impossible jumps: consecutive GLOBAL_POSITION_INT fixes farther apart than
  ``single_autopilot_speed_mps`` times their boot-time difference plus
  ``single_autopilot_noise_m`` (the vehicles are on the ground, disarmed); two autopilots at
  two places jump between them at every interleaved step, whatever their clocks;
- heartbeat rate: more HEARTBEATs than ``single_autopilot_heartbeat_factor`` times one
  autopilot's rate over the recording, plus 2 (two autopilots at one place booted within one
  report period of each other show only this; it needs a recording longer than ~8 s).

A vehicle is flagged when one stream has at least ``single_autopilot_min_steps`` impossible
steps and at least ``single_autopilot_min_fraction`` of its steps are, or on the heartbeat
rate. Not used, because they do not hold on both PX4 SIH and the simulator or raise false
alarms: heartbeat intervals (two 1 Hz clocks in phase look like one), home jumps (HOME_POSITION
comes at 0.5 Hz: one or two in the window), alternating armed / mode reports (two vehicles on
the ground report the same), a second system on the connection (MAVSDK merges one id into
one system). Not seen: a second autopilot at the same place (within ~``noise_m`` plus the
distance it could move in a report period) booted within one report period of the first, on
a recording shorter than ~8 s.

Window: the fleet's connection starts the recording (fleet.mission.connect), so the health
wait, the GPS-origin read and the camera set-up count; the preflight looks once before its
first command (when the window has already passed) and again at its end, which comes no
earlier than ``single_autopilot_window_s`` after the recording started, then stops the
recording (its callbacks hold the GIL). A ground restarted after a crash reads the same rule
over the same window while it reconnects (fleet.mission.recovery_guard: the vehicle is landed).
In flight (fleet.mission.flight_watch, ``single_autopilot_in_flight``) the link records
GLOBAL_POSITION_INT only and the rule reads the last ``single_autopilot_flight_window_s``
(``evidence_of(..., window_s=...)``). Measured figures: docs/design-choices.md.
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from fleet.errors import AutopilotEvidence, DuplicateAutopilot, StreamSteps
from fleet.link.protocol import VehicleLink
from fleet.link.report_watch import POSITION_STREAM, STAMPED, Report, ReportWatch
from fleet.params import FlightTolerances
from planner.frames import geodetic_to_enu
from planner.params import GeoOrigin

log = logging.getLogger(__name__)
HEARTBEAT_SLACK = 2  # a heartbeat delayed into the span and the one at its start


def impossible_steps(boot_s: np.ndarray, pos_m: np.ndarray | None,
                     tol: FlightTolerances) -> tuple[int, int, float]:
    """The steps between consecutive reports (arrival order) that one autopilot cannot make:
    (boot time going back, jumps, largest distance of an impossible step in m; 0 if none).

    boot_s: (n,) float, the autopilot's time since boot, s. pos_m: (n, 3) float, positions in
    one local Cartesian frame, m, or None (no positions: boot time only). A jump: boot time not
    going back and the distance above ``speed * dt + noise``."""
    boot = np.asarray(boot_s, dtype=np.float64)
    if boot.ndim != 1:
        raise ValueError(f"boot_s must be (n,), got {boot.shape}")
    if len(boot) < 2:
        return 0, 0, 0.0
    dt = np.diff(boot)
    back = dt < 0
    if pos_m is None:
        return int(back.sum()), 0, 0.0
    pos = np.asarray(pos_m, dtype=np.float64)
    if pos.shape != (len(boot), 3):
        raise ValueError(f"pos_m must be ({len(boot)}, 3), got {pos.shape}")
    dist = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    jump = ~back & (dist > tol.single_autopilot_speed_mps * dt + tol.single_autopilot_noise_m)
    bad = back | jump
    return int(back.sum()), int(jump.sum()), float(dist[bad].max()) if bad.any() else 0.0


def reference_impossible_steps(boot_s: list[float], pos_m: list[tuple[float, float, float]]
                               | None, tol: FlightTolerances) -> tuple[int, int, float]:
    """``impossible_steps`` one step at a time (the reference it is tested against)."""
    back = jumps = 0
    worst = 0.0
    for i in range(1, len(boot_s)):
        dt = boot_s[i] - boot_s[i - 1]
        d = 0.0 if pos_m is None else math.dist(pos_m[i], pos_m[i - 1])
        if dt < 0:
            back += 1
        elif pos_m is not None and d > (tol.single_autopilot_speed_mps * dt
                                        + tol.single_autopilot_noise_m):
            jumps += 1
        else:
            continue
        worst = max(worst, d)
    return back, jumps, worst


def report_positions_m(reports: list[Report]) -> np.ndarray | None:
    """(n, 3) ENU metres about the first report's position (None: a report without one)."""
    lla = [r.lla for r in reports]
    if not lla or any(p is None for p in lla):
        return None
    arr = np.array(lla, dtype=np.float64)
    return geodetic_to_enu(arr, GeoOrigin(lat=arr[0, 0], lon=arr[0, 1], alt=arr[0, 2]))


def last_clean_report(reports: list[Report], tol: FlightTolerances) -> Report | None:
    """The last report before the first impossible step of ``reports`` (arrival order): the
    last one that is surely the autopilot heard before (None: no impossible step, or the first
    step already is one)."""
    if len(reports) < 2:
        return None
    boot = np.array([r.boot_s for r in reports])
    dt = np.diff(boot)
    bad = dt < 0
    pos = report_positions_m(reports)
    if pos is not None:
        dist = np.linalg.norm(np.diff(pos, axis=0), axis=1)
        bad |= dist > tol.single_autopilot_speed_mps * dt + tol.single_autopilot_noise_m
    first = int(np.argmax(bad)) if bad.any() else -1
    return reports[first] if first > 0 else None


def steps_threshold(steps: int, tol: FlightTolerances) -> float:
    """The impossible steps of one stream that flag it, out of ``steps`` steps."""
    return max(tol.single_autopilot_min_steps, tol.single_autopilot_min_fraction * steps)


def read_watch(watch: ReportWatch, system_id: int, now_s: float, tol: FlightTolerances,
               window_s: float | None = None) -> tuple[AutopilotEvidence, bool]:
    """The rule over what ``watch`` heard (module docstring): since its start, or
    (``window_s``) over the reports that arrived in the last ``window_s`` (the in-flight watch,
    fleet.mission.flight_watch); (the counts, whether they flag the vehicle)."""
    started = watch.started_s if math.isfinite(watch.started_s) else now_s
    since_s = started if window_s is None else max(started, now_s - window_s)
    span_s = max(0.0, now_s - since_s)
    flagged = False
    streams = []
    for stream in watch.streams:
        reports = watch.reports_since(stream, since_s)
        pos = report_positions_m(reports) if stream == POSITION_STREAM else None
        back, jumps, worst = impossible_steps(np.array([r.boot_s for r in reports]), pos, tol)
        if back + jumps >= steps_threshold(max(0, len(reports) - 1), tol):
            flagged = True
        streams.append(StreamSteps(stream, len(reports), back, jumps, worst))
    heartbeats = len(watch.heartbeats_since(since_s))
    hb_max = (tol.single_autopilot_heartbeat_factor * tol.single_autopilot_heartbeat_hz * span_s
              + HEARTBEAT_SLACK)
    ev = AutopilotEvidence(system_id=system_id, window_s=span_s, streams=tuple(streams),
                           heartbeats=heartbeats, heartbeats_max=hb_max)
    return ev, flagged or heartbeats > hb_max


def evidence_of(watch: ReportWatch, system_id: int, now_s: float, tol: FlightTolerances,
                window_s: float | None = None) -> AutopilotEvidence | None:
    """What ``watch`` heard that one autopilot cannot send (None: nothing; ``read_watch``)."""
    ev, flagged = read_watch(watch, system_id, now_s, tol, window_s)
    return ev if flagged else None


@dataclass
class WatchMargin:
    """How close one vehicle's readings came to the rule's thresholds (the in-flight watch's
    false-alarm margin, reported): ``reads`` readings; the most impossible steps of a stream
    in one reading (``most_steps``) and that reading's threshold (``threshold_then``); the
    heartbeats of the reading with the most for its bound (``most_heartbeats``,
    ``heartbeats_max_then``); ``reports`` the most reports in one reading."""

    reads: int = 0
    most_steps: int = 0
    threshold_then: float = math.inf
    most_heartbeats: int = 0
    heartbeats_max_then: float = math.inf
    reports: int = 0

    def add(self, ev: AutopilotEvidence, tol: FlightTolerances) -> None:
        self.reads += 1
        for st in ev.streams:
            bad = st.clock_back + st.jumps
            thr = steps_threshold(max(0, st.reports - 1), tol)
            self.reports = max(self.reports, st.reports)
            if bad > self.most_steps or (bad == self.most_steps and thr < self.threshold_then):
                self.most_steps, self.threshold_then = bad, thr
        # the reading with the most heartbeats for its bound (a ratio: early short readings
        # have few of both)
        if ev.heartbeats * self.heartbeats_max_then > self.most_heartbeats * ev.heartbeats_max \
                or self.reads == 1:
            self.most_heartbeats, self.heartbeats_max_then = ev.heartbeats, ev.heartbeats_max


def start_watches(vehicles: Mapping[str, VehicleLink], tol: FlightTolerances) -> None:
    """Every vehicle's report watch on (kept on if it is: fleet.mission.connect starts it)."""
    if not tol.single_autopilot_guard:
        log.warning("single-autopilot guard off (single_autopilot_guard): a second autopilot "
                    "with a vehicle's system id would not be seen")
        return
    for v in vehicles.values():
        start_watch(v)


def start_watch(v: VehicleLink, streams: tuple[str, ...] = STAMPED) -> None:
    """``v``'s report watch of ``streams`` on (a WARNING when its link cannot record: not
    guarded)."""
    if not v.start_report_watch(streams):
        log.warning("%s: its link cannot record its reports: not guarded against a second "
                    "autopilot with its system id", v.id)


def stop_watches(vehicles: Mapping[str, VehicleLink]) -> None:
    for v in vehicles.values():
        v.stop_report_watch()


def _watched(vehicles: Mapping[str, VehicleLink]) -> list[VehicleLink]:
    return [v for v in vehicles.values() if v.telemetry.report_watch.active]


def window_left_s(vehicles: Mapping[str, VehicleLink], tol: FlightTolerances) -> float:
    """Seconds until every watch recorded ``single_autopilot_window_s`` (0: done)."""
    watched = _watched(vehicles)
    if not watched:
        return 0.0
    end_s = max(v.telemetry.report_watch.started_s for v in watched) \
        + tol.single_autopilot_window_s
    return max(0.0, end_s - watched[0].now_s())


async def wait_window(vehicles: Mapping[str, VehicleLink], tol: FlightTolerances) -> None:
    """Until the observation window has passed on every watched link (the link's clock)."""
    left_s = window_left_s(vehicles, tol)
    if left_s > 0:
        log.info("single-autopilot guard: recording %.1f s more (window %.1f s)", left_s,
                 tol.single_autopilot_window_s)
        await asyncio.sleep(left_s)


def duplicates_heard(vehicles: Mapping[str, VehicleLink],
                     tol: FlightTolerances) -> dict[str, AutopilotEvidence]:
    """The evidence of every vehicle whose link's recording (started) heard more than one
    autopilot with its system id; links that never recorded are skipped."""
    evidence: dict[str, AutopilotEvidence] = {}
    for vid, v in vehicles.items():
        watch = v.telemetry.report_watch
        if not math.isfinite(watch.started_s):
            continue
        ev = evidence_of(watch, v.telemetry.system_id, v.now_s(), tol)
        if ev is not None:
            evidence[vid] = ev
    return evidence


def raise_if_duplicates(vehicles: Mapping[str, VehicleLink], tol: FlightTolerances,
                        failures: Mapping[str, list[str]] | None = None) -> None:
    """``DuplicateAutopilot`` (logged as a WARNING) naming every vehicle whose link heard more
    than one autopilot, with the other preflight ``failures``; nothing when none did."""
    if not tol.single_autopilot_guard:
        return
    evidence = duplicates_heard(vehicles, tol)
    if not evidence:
        return
    for vid, ev in sorted(evidence.items()):
        log.warning("%s: %s: nothing is armed", vid, ev.describe())
    raise DuplicateAutopilot(evidence, dict(failures or {}))
