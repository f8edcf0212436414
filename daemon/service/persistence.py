"""The daemon's mission directories, on top of ``fleet.mission.records.MissionRecorder``.

Each mission the daemon flies gets ``<missions_dir>/<UTC yyyymmddTHHMMSSZ>-<id>/`` with the plan,
a config snapshot with secrets removed, ``events.jsonl``, 10 Hz telemetry per vehicle, the capture
manifest, ``state.json`` (rewritten atomically at every state change and every 0.5 s: the last
state and mission time; the daemon's states only, numbered so that a queued older write never
replaces a newer one: the fleet's own phase writes are off, ``MissionRecorder.phase_states``)
and, at the end, ``summary.json`` (atomic). Streams are flushed at least once a second, so a
crash loses at most about a second.

The end, in this order (daemon.service.mission_ops): the terminal state in state.json, then
``finish`` (summary.json; telemetry and state writes stop), then the ``summary`` event and the
final state change (e.g. ``RETURNING -> ABORTED``) appended to events.jsonl, then the report's
event, and only then ``close``: every event of the mission, its last state included, is on disk
(events after ``close`` are not recorded there).

Summary figures computed here from the telemetry the daemon saw (``TelemetryStats``):

- ``flown_length_m``: per vehicle, the sum of the distances between consecutive positions (plan
  ENU) while in the air;
- ``jerk_energy``: per vehicle, the integral over time of the squared jerk norm (m^2/s^5): the
  ENU velocities are resampled on a uniform 10 Hz grid, differentiated twice by a Savitzky-Golay
  filter (window 7 samples, cubic, i.e. a local least-squares fit over 0.6 s that damps GPS-noise),
  squared and summed times dt. This is the telemetry counterpart of the planner's eq. 13 energy;
  it includes the take-off and landing legs and the noise of the measured velocity, so it is
  larger than the planned figure;
- ``min_separation_m``: the smallest distance between two airborne vehicles at any telemetry tick
  (with the time it happened and the pair).

A directory that cannot be made whole at ``start`` (disk full: ENOSPC, named in the error) is
removed again, so no half-made mission is listed as unfinished. A daemon restarted after a crash
continues an unfinished mission's directory as its next run (``MissionLog.reopen``, see
fleet.mission.records: appended, every record tagged with ``run``); the summary then covers the
recovered run (its telemetry figures) and says ``run`` and ``recovered``.
"""

from __future__ import annotations

import json
import logging
import math
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from fleet.errors import FleetError
from fleet.mission import MissionRecorder, find_unfinished, os_error_text
from planner.errors import PlannerError
from planner.io import plan_to_json

if TYPE_CHECKING:
    from planner.io import Plan

log = logging.getLogger(__name__)

JERK_GRID_HZ = 10.0
JERK_WINDOW = 7


@dataclass
class _Track:
    t_s: list[float] = field(default_factory=list)
    pos_enu: list[tuple[float, float, float]] = field(default_factory=list)
    vel_enu: list[tuple[float, float, float]] = field(default_factory=list)
    length_m: float = 0.0
    last_pos: tuple[float, float, float] | None = None


def jerk_energy(t_s: np.ndarray, vel_enu: np.ndarray) -> float:
    """Integral of |jerk|^2 dt from velocity samples. t_s: (n,) s increasing; vel_enu: (n, 3) m/s.

    Returns 0 for fewer than JERK_WINDOW samples or a span under one grid step.
    """
    # imported here, at a mission's summary: scipy.signal is half of the daemon's start-up
    # imports (~1 s of CPU idle, several seconds on a loaded machine)
    from scipy.signal import savgol_filter

    t = np.asarray(t_s, dtype=float)
    v = np.asarray(vel_enu, dtype=float)
    if t.ndim != 1 or v.shape != (t.size, 3):
        raise ValueError(f"t_s (n,) and vel_enu (n, 3) expected, got {t.shape} and {v.shape}")
    keep = np.concatenate([[True], np.diff(t) > 1e-6])
    t, v = t[keep], v[keep]
    dt = 1.0 / JERK_GRID_HZ
    if t.size < JERK_WINDOW or t[-1] - t[0] < dt * JERK_WINDOW:
        return 0.0
    grid = np.arange(t[0], t[-1], dt)
    vg = np.stack([np.interp(grid, t, v[:, k]) for k in range(3)], axis=1)
    jerk = savgol_filter(vg, JERK_WINDOW, 3, deriv=2, delta=dt, axis=0)
    return float(np.sum(jerk ** 2) * dt)


class TelemetryStats:
    """Accumulates the summary figures from telemetry snapshots (see the module docstring)."""

    def __init__(self) -> None:
        self._tracks: dict[str, _Track] = {}
        self.min_separation_m = math.inf
        self.min_separation_t_s: float | None = None
        self.min_separation_pair: tuple[str, str] | None = None
        self.first_t_s: float | None = None
        self.last_t_s: float | None = None

    def add(self, t_s: float, vehicles: dict[str, dict[str, Any]]) -> None:
        """One tick at wall time ``t_s`` (monotonic s): ``vehicles[id]`` has ``pos_enu`` (3,),
        ``vel_enu`` (3,), ``in_air``. Only ticks with an airborne vehicle count for the time."""
        airborne: list[tuple[str, np.ndarray]] = []
        for vid, v in vehicles.items():
            pos, vel = v.get("pos_enu"), v.get("vel_enu")
            if pos is None or vel is None:
                continue
            p = (float(pos[0]), float(pos[1]), float(pos[2]))
            tr = self._tracks.setdefault(vid, _Track())
            in_air = bool(v.get("in_air", True))
            if in_air:
                if tr.last_pos is not None:
                    tr.length_m += math.dist(tr.last_pos, p)
                tr.last_pos = p
                airborne.append((vid, np.asarray(p)))
            else:
                tr.last_pos = None
            tr.t_s.append(t_s)
            tr.pos_enu.append(p)
            tr.vel_enu.append((float(vel[0]), float(vel[1]), float(vel[2])))
        if airborne:
            if self.first_t_s is None:
                self.first_t_s = t_s
            self.last_t_s = t_s
        for i in range(len(airborne)):
            for j in range(i + 1, len(airborne)):
                d = float(np.linalg.norm(airborne[i][1] - airborne[j][1]))
                if d < self.min_separation_m:
                    self.min_separation_m = d
                    self.min_separation_t_s = t_s
                    self.min_separation_pair = (airborne[i][0], airborne[j][0])

    def summary(self) -> dict[str, Any]:
        per: dict[str, dict[str, Any]] = {}
        for vid, tr in sorted(self._tracks.items()):
            per[vid] = {
                "flown_length_m": round(tr.length_m, 3),
                "jerk_energy": round(jerk_energy(np.array(tr.t_s), np.array(tr.vel_enu)), 4)
                if tr.t_s else 0.0,
                "samples": len(tr.t_s),
            }
        finite = math.isfinite(self.min_separation_m)
        return {
            "flown_length_m": round(sum(p["flown_length_m"] for p in per.values()), 3),
            "jerk_energy": round(sum(p["jerk_energy"] for p in per.values()), 4),
            "jerk_energy_units": "m^2/s^5 (integral of squared jerk, from telemetry velocity)",
            "min_separation_m": round(self.min_separation_m, 3) if finite else None,
            "min_separation_t_s": self.min_separation_t_s,
            "min_separation_pair": list(self.min_separation_pair or []) or None,
            "flight_time_s": (self.last_t_s - self.first_t_s)
            if self.first_t_s is not None and self.last_t_s is not None else 0.0,
            "vehicles": per,
        }


class MissionLog:
    """One mission directory of the daemon: recorder + config snapshot + summary figures."""

    def __init__(self, recorder: MissionRecorder, write_telemetry: bool = True) -> None:
        self.recorder = recorder
        recorder.phase_states = False  # state.json: the daemon's states only (``state``)
        self.stats = TelemetryStats()
        self.write_telemetry = write_telemetry
        #: summary.json is written (telemetry and state.json writes stop; events go on)
        self.finished = False
        #: the streams are closed (nothing more is recorded)
        self.closed = False
        #: the terminal state is in state.json: later (queued) state writes are dropped
        self.state_final = False
        self.summary_extra: dict[str, Any] = {"run": recorder.run}

    @classmethod
    def create(cls, root_dir: str | Path, label: str, config_snapshot: dict[str, Any],
               plan_path: str | Path | None, plan: Plan | None = None) -> MissionLog:
        """A new mission directory with its config snapshot and plan: ``plan`` (the one in
        memory, the one flown) serialised, else a copy of ``plan_path``; on any failure the
        directory is removed again and ``FleetError`` names the cause (ENOSPC spelled out)."""
        rec = MissionRecorder.create(root_dir, label)
        try:
            rec.write_config_snapshot(config_snapshot)
            if plan is not None:  # not re-read from disk: the file may have changed since
                dst = rec.dir / "plan.json"
                rec.write_plan(json.loads(plan_to_json(plan, str(plan_path or dst),
                                                       plan_file=str(dst))))
            elif plan_path is not None:
                rec.write_plan(plan_path)
        except (OSError, PlannerError) as err:
            rec.close()
            shutil.rmtree(rec.dir, ignore_errors=True)
            log.error("mission directory %s removed again: %s", rec.dir, err)
            why = os_error_text(err) if isinstance(err, OSError) else str(err)
            raise FleetError(f"cannot write the mission directory {rec.dir}: "
                             f"{why}; nothing was kept") from err
        return cls(rec)

    @classmethod
    def reopen(cls, directory: str | Path) -> MissionLog:
        """Continue an unfinished mission directory as its next run (see fleet.mission.records)."""
        ml = cls(MissionRecorder.reopen(directory))
        ml.summary_extra["recovered"] = True
        return ml

    @property
    def directory(self) -> Path:
        return self.recorder.dir

    def event(self, event: dict[str, Any]) -> None:
        """Appended to events.jsonl until ``close`` (also after the summary: the mission's
        last state change comes after it)."""
        if self.closed:
            return
        try:
            self.recorder.event(event)
        except OSError as err:  # disk full: the flight goes on, the event is on zenoh
            log.error("cannot record event %s in %s: %s", event.get("kind"), self.directory,
                      os_error_text(err))

    def state_seq(self) -> int:
        """The number of a state.json write, taken on the loop with the state it writes."""
        return self.recorder.state_seq()

    def state(self, state: str, mission_time_s: float, final: bool = False,
              seq: int | None = None, **extra: Any) -> None:
        """state.json (the daemon's state, lower case; the fleet's phase is ``fleet_phase`` in
        ``extra``): its one writer, the recorder, writes it only when ``seq`` (``state_seq``)
        is newer than the state on disk. ``final``: the mission's terminal state, written
        once, before its summary: nothing written after it replaces it."""
        if self.finished or self.state_final:
            return
        self.recorder.state(state.lower(), mission_time_s, seq=seq, **extra)
        if final:
            self.state_final = True

    def telemetry(self, t_s: float, vehicles: dict[str, dict[str, Any]],
                  records: list[dict[str, Any]]) -> None:
        """One 10 Hz tick: statistics from ``vehicles``; ``records`` go to the telemetry log."""
        if self.finished:
            return
        self.stats.add(t_s, vehicles)
        if self.write_telemetry:
            for r in records:
                self.recorder.telemetry(r)

    def finish(self, summary: dict[str, Any]) -> dict[str, Any]:
        """Write summary.json (atomic): ``summary`` plus the telemetry figures. events.jsonl
        stays open until ``close``."""
        if self.finished or self.closed:
            return {}
        full = {"schema": "reconfleet.summary/1", **self.stats.summary(), **self.summary_extra,
                **summary}
        self.recorder.write_summary(full)
        self.finished = True
        log.info("mission summary written to %s", self.directory / "summary.json")
        return full

    def close(self) -> None:
        """Flush and close every stream (idempotent)."""
        self.closed = True
        self.recorder.close()


def unfinished_missions(root_dir: str | Path) -> list[dict[str, Any]]:
    """Missions that did not finish (crash, SIGKILL): path, state, mission_time_s, id."""
    out = []
    for info in find_unfinished(root_dir):
        info = dict(info)
        info["mission_id"] = Path(info["path"]).name
        if isinstance(info.get("state"), str):
            info["state"] = info["state"].upper()
        out.append(info)
    return out
