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
over the same window while it reconnects (fleet.mission.recovery_guard: the vehicle is landed);
nothing watches in flight. Measured figures: docs/design-choices.md.
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Mapping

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


def evidence_of(watch: ReportWatch, system_id: int, now_s: float,
                tol: FlightTolerances) -> AutopilotEvidence | None:
    """What ``watch`` heard that one autopilot cannot send (None: nothing; module docstring)."""
    span_s = max(0.0, now_s - watch.started_s) if math.isfinite(watch.started_s) else 0.0
    flagged = False
    streams = []
    for stream in STAMPED:
        reports = watch.reports(stream)
        pos = report_positions_m(reports) if stream == POSITION_STREAM else None
        back, jumps, worst = impossible_steps(np.array([r.boot_s for r in reports]), pos, tol)
        steps = max(0, len(reports) - 1)
        if back + jumps >= max(tol.single_autopilot_min_steps,
                               tol.single_autopilot_min_fraction * steps):
            flagged = True
        streams.append(StreamSteps(stream, len(reports), back, jumps, worst))
    heartbeats = len(watch.heartbeats())
    hb_max = (tol.single_autopilot_heartbeat_factor * tol.single_autopilot_heartbeat_hz * span_s
              + HEARTBEAT_SLACK)
    if not (flagged or heartbeats > hb_max):
        return None
    return AutopilotEvidence(system_id=system_id, window_s=span_s, streams=tuple(streams),
                             heartbeats=heartbeats, heartbeats_max=hb_max)


def start_watches(vehicles: Mapping[str, VehicleLink], tol: FlightTolerances) -> None:
    """Every vehicle's report watch on (kept on if it is: fleet.mission.connect starts it)."""
    if not tol.single_autopilot_guard:
        log.warning("single-autopilot guard off (single_autopilot_guard): a second autopilot "
                    "with a vehicle's system id would not be seen")
        return
    for v in vehicles.values():
        start_watch(v)


def start_watch(v: VehicleLink) -> None:
    """``v``'s report watch on (a WARNING when its link cannot record: not guarded)."""
    if not v.start_report_watch():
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
