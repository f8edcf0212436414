"""The mission directory: everything a flight leaves behind, written so a crash loses nothing.

Layout of ``<root>/<UTC yyyymmddTHHMMSSZ>-<label>/``:

- ``plan.json`` (a copy of the plan flown, atomic), ``config.json`` (config snapshot, atomic);
- ``events.jsonl``: one JSON object a line, flushed at every event;
- ``telemetry-<vehicle>.jsonl``: per-vehicle telemetry in the plan frame (the caller decides the
  rate, 10 Hz by default), flushed about every second;
- ``captures.csv`` and ``captures.json``: the capture manifest (geotags), CSV appended and flushed
  at each capture, JSON rewritten atomically;
- ``state.json`` (atomic): the last state and mission time, for crash recovery; one writer
  (``state``: numbered, an older state never replaces a newer one, whatever thread writes),
  one vocabulary (the fleet's phases, or the daemon's states when a daemon owns the directory:
  ``phase_states`` False);
- ``summary.json`` (atomic): written once at the end; its presence marks a finished mission.
  ``finish`` writes it and closes the streams; ``write_summary`` writes it and leaves
  ``events.jsonl`` open, so what ends the mission (its last state change) is appended after
  the summary and before ``close``. An event or telemetry record after ``close`` is dropped
  (logged at DEBUG), never raised into the flight code.

A failed write of a stream, ``state.json`` or the capture manifest (disk full: ENOSPC) is never
raised into the flight code either (recording is not flying: a ``set_phase`` that raised would stop
the landing): the file goes into ``write_errors`` with its first error, logged at ERROR once
(DEBUG after), and ``on_write_error`` is called once per file (FleetMission emits a
``record_failed`` event from it). ``write_summary`` still raises: its caller says it.

Runs: a mission directory may hold more than one run. Run 1 is the flight the directory was made
for; a ground station restarted after a crash continues an unfinished directory with
``MissionRecorder.reopen`` (run 2, 3, ...): the streams are appended to, never rewritten, and every
event, telemetry record and ``state.json`` carries ``run``, so each run's records stay whole.

Atomic = written to a temporary file in the same directory, fsynced, then ``os.replace``d.
"""

from __future__ import annotations

import csv
import errno
import io
import itertools
import json
import logging
import math
import re
import shutil
import threading
import time
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from fleet.errors import FleetError
from planner import atomic

log = logging.getLogger(__name__)

_TERMINAL_STATES = frozenset({"landed", "aborted", "failed", "finished"})
CAPTURE_FIELDS = (
    "index", "vehicle", "mission_time_s", "planned_time_s", "utc_time",
    "planned_lat", "planned_lon", "planned_alt_m",
    "planned_e_m", "planned_n_m", "planned_u_m",
    "actual_lat", "actual_lon", "actual_alt_m",
    "actual_e_m", "actual_n_m", "actual_u_m",
    "heading_deg", "planned_heading_deg", "gimbal_pitch_deg", "position_error_m", "virtual",
    "camera_result",
)


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        return _jsonable(x.item())
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, Path):
        return str(x)
    return x


def _dumps(obj: Any) -> str:
    """JSON with numpy values converted and non-finite floats as null."""
    return json.dumps(_jsonable(obj), separators=(",", ":"))


class _suppress:
    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc: object) -> bool:
        return True


def _label(s: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]+", "-", s).strip("-")[:40] or "mission"


class MissionRecorder:
    """Writes one mission directory. Use ``MissionRecorder.create(root, label)``."""

    def __init__(self, directory: Path, run: int = 1) -> None:
        self.dir = Path(directory)
        self.run = run
        self._events: TextIO = open(self.dir / "events.jsonl", "a", encoding="utf-8")  # noqa: SIM115
        self._telemetry: dict[str, TextIO] = {}
        self._telemetry_flushed_s = time.monotonic()
        self._captures_csv: TextIO | None = None
        self._captures: list[dict[str, Any]] = []
        self._capture_lock = threading.Lock()  # capture() may be called from worker threads
        self.finished = False
        self.closed = False
        #: files whose writes failed: name -> the first error (ENOSPC spelled out)
        self.write_errors: dict[str, str] = {}
        #: called once per file, ``(file name, error)``, at its first failed write (maybe from
        #: the capture manifest's worker thread)
        self.on_write_error: Callable[[str, str], None] | None = None
        #: the fleet's phase changes write state.json (fleet.mission.core.set_phase); False
        #: when a daemon owns the directory: it writes its own states, one vocabulary
        self.phase_states = True
        self._state_seq = itertools.count(1)  # state.json's sequence numbers (``state``)
        self._state_lock = threading.Lock()  # around "newer than the one on disk?" + write
        self._state_written = 0

    def _write_failed(self, name: str, err: OSError) -> None:
        """A write of ``name`` failed: named once (see the module docstring), never raised."""
        if name in self.write_errors:
            log.debug("mission %s: %s not written: %s", self.dir.name, name, err)
            return
        text = os_error_text(err)
        self.write_errors[name] = text
        log.error("mission %s: cannot write %s: %s; the flight goes on, these records are lost",
                  self.dir.name, name, text)
        if self.on_write_error is not None:
            try:
                self.on_write_error(name, text)
            except Exception:
                log.exception("on_write_error callback failed")

    @classmethod
    def create(cls, root_dir: str | Path, label: str = "mission") -> MissionRecorder:
        root = Path(root_dir)
        try:
            root.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise FleetError(f"cannot create the missions directory {root}: {err}") from err
        stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
        base = f"{stamp}-{_label(label)}"
        for k in range(1000):
            d = root / (base if k == 0 else f"{base}-{k}")
            try:
                d.mkdir()
            except FileExistsError:
                continue
            except OSError as err:
                raise FleetError(f"cannot create the mission directory {d}: "
                                 f"{os_error_text(err)}") from err
            try:
                rec = cls(d)
            except OSError as err:  # e.g. ENOSPC: leave no half-made directory behind
                shutil.rmtree(d, ignore_errors=True)
                raise FleetError(f"cannot create the mission directory {d}: "
                                 f"{os_error_text(err)}") from err
            log.info("mission directory %s", d)
            return rec
        raise FleetError(f"cannot find a free mission directory name under {root}")

    @classmethod
    def reopen(cls, directory: str | Path) -> MissionRecorder:
        """Continue an unfinished mission directory as its next run (append only).

        The run number is one more than the last ``state.json`` says (1 when it says none);
        the capture manifest already there is kept."""
        d = Path(directory)
        if (d / "summary.json").exists():
            raise FleetError(f"mission {d.name} is finished (summary.json present)")
        prev = 1
        with _suppress():
            prev = int(json.loads((d / "state.json").read_text(encoding="utf-8")).get("run") or 1)
        rec = cls(d, run=prev + 1)
        with _suppress():
            old = json.loads((d / "captures.json").read_text(encoding="utf-8"))
            rec._captures = list(old.get("captures") or [])
        log.info("mission directory %s reopened for run %d", d, rec.run)
        return rec

    # --- one-shot files ------------------------------------------------------------------
    def write_plan(self, plan: str | Path | dict[str, Any]) -> None:
        dst = self.dir / "plan.json"
        if isinstance(plan, dict):
            atomic.write_text(dst, json.dumps(_jsonable(plan), indent=1))
            return
        atomic.copy_file(plan, dst)

    def write_config_snapshot(self, config: dict[str, Any]) -> None:
        atomic.write_text(self.dir / "config.json", json.dumps(_jsonable(config), indent=1))

    # --- streams -------------------------------------------------------------------------
    def event(self, event: dict[str, Any]) -> None:
        if self.closed:
            log.debug("mission %s closed: event %s not recorded", self.dir.name,
                      event.get("kind"))
            return
        rec = {"utc": datetime.now(UTC).isoformat(timespec="milliseconds"), "run": self.run,
               **event}
        try:
            self._events.write(_dumps(rec) + "\n")
            self._events.flush()
        except OSError as err:
            self._write_failed("events.jsonl", err)

    def telemetry(self, record: dict[str, Any]) -> None:
        """One telemetry record; ``record["vehicle_id"]`` chooses the per-vehicle file."""
        if self.closed:
            return
        vid = _label(str(record.get("vehicle_id", "fleet")))
        name = f"telemetry-{vid}.jsonl"
        try:
            f = self._telemetry.get(vid)
            if f is None:
                f = open(self.dir / name, "a", encoding="utf-8")  # noqa: SIM115
                self._telemetry[vid] = f
            f.write(_dumps({**record, "run": self.run}) + "\n")
        except OSError as err:
            self._write_failed(name, err)
        now = time.monotonic()
        if now - self._telemetry_flushed_s >= 1.0:
            self.flush()
            self._telemetry_flushed_s = now

    def capture(self, record: dict[str, Any]) -> None:
        """One capture manifest row (fields: ``CAPTURE_FIELDS``). Thread-safe."""
        with self._capture_lock:
            if self.closed:
                log.warning("mission %s closed: capture %s not recorded", self.dir.name,
                            record.get("index"))
                return
            try:
                self._capture(record)
            except OSError as err:
                self._write_failed("captures.csv, captures.json", err)

    def _capture(self, record: dict[str, Any]) -> None:
        row = {k: record.get(k) for k in CAPTURE_FIELDS}
        self._captures.append(_jsonable(row))
        if self._captures_csv is None:
            path = self.dir / "captures.csv"
            new = not path.exists()
            self._captures_csv = open(path, "a", encoding="utf-8", newline="")  # noqa: SIM115
            if new:
                csv.writer(self._captures_csv).writerow(CAPTURE_FIELDS)
        buf = io.StringIO()
        csv.writer(buf).writerow(["" if row[k] is None else row[k] for k in CAPTURE_FIELDS])
        self._captures_csv.write(buf.getvalue())
        self._captures_csv.flush()
        atomic.write_text(self.dir / "captures.json",
                     json.dumps({"schema": "reconfleet.captures/1", "captures": self._captures},
                                indent=1))

    @property
    def captures(self) -> list[dict[str, Any]]:
        return list(self._captures)

    def state_seq(self) -> int:
        """The next state.json sequence number. Taken where the state is read (the event
        loop), the write may run later in another thread (``state(..., seq=)``)."""
        return next(self._state_seq)  # itertools.count: atomic under the GIL

    def state(self, state: str, mission_time_s: float, seq: int | None = None,
              **extra: Any) -> bool:
        """state.json (atomic) with ``state``, its sequence number ``seq`` (``state_seq``; None:
        the next one now) as ``write_seq``, ``run`` and ``extra``. One writer whatever the
        thread: a state whose number is not newer than the one on disk is not written (a
        write queued in an I/O thread never replaces a newer state). True: written."""
        if seq is None:
            seq = self.state_seq()
        with self._state_lock:
            if seq <= self._state_written:
                log.debug("state.json: %s (write %d) is older than the one on disk (%d)",
                          state, seq, self._state_written)
                return False
            try:
                atomic.write_text(self.dir / "state.json", json.dumps(_jsonable({
                    "state": state, "mission_time_s": mission_time_s, "run": self.run,
                    "write_seq": seq,
                    "updated_utc": datetime.now(UTC).isoformat(timespec="milliseconds"),
                    **extra})))
            except OSError as err:
                self._write_failed("state.json", err)
                return False
            self._state_written = seq
            return True

    def flush(self) -> None:
        if self.closed:
            return
        for vid, f in self._telemetry.items():
            try:
                f.flush()
            except OSError as err:
                self._write_failed(f"telemetry-{vid}.jsonl", err)
        try:
            self._events.flush()
        except OSError as err:
            self._write_failed("events.jsonl", err)

    def write_summary(self, summary: dict[str, Any]) -> None:
        """summary.json (atomic; captures.json too if no capture made one): the mission is
        finished. The streams are flushed and stay open until ``close``."""
        self.flush()
        if not self.captures and not (self.dir / "captures.json").exists():
            atomic.write_text(self.dir / "captures.json",
                         json.dumps({"schema": "reconfleet.captures/1", "captures": []}))
        atomic.write_text(self.dir / "summary.json", json.dumps(_jsonable(summary), indent=1))
        self.finished = True

    def finish(self, summary: dict[str, Any]) -> None:
        """``write_summary``, then ``close``."""
        self.write_summary(summary)
        self.close()

    def close(self) -> None:
        """Flush and close the streams (idempotent); later records are dropped."""
        if self.closed:
            return
        self.closed = True
        for f in [self._events, *self._telemetry.values(),
                  *([self._captures_csv] if self._captures_csv else [])]:
            with _suppress():
                f.flush()
            with _suppress():
                f.close()


def os_error_text(err: OSError) -> str:
    """An OSError for an operator: ENOSPC and EDQUOT are named, the rest as the OS says it."""
    names = {errno.ENOSPC: "no space left on device (ENOSPC)",
             errno.EDQUOT: "disk quota exceeded (EDQUOT)"}
    name = names.get(err.errno or 0)
    where = f" ({err.filename})" if err.filename else ""
    return f"{name}{where}" if name else str(err)


def find_unfinished(root_dir: str | Path) -> list[dict[str, Any]]:
    """Missions under ``root_dir`` whose state is not terminal and that have no summary."""
    root = Path(root_dir)
    out: list[dict[str, Any]] = []
    if not root.is_dir():
        return out
    for d in sorted(p for p in root.iterdir() if p.is_dir()):
        if (d / "summary.json").exists():
            continue
        info: dict[str, Any] = {"path": str(d), "state": None, "mission_time_s": None}
        try:
            info.update(json.loads((d / "state.json").read_text(encoding="utf-8")))
        except (OSError, ValueError):
            if not (d / "events.jsonl").exists():
                continue
        if info.get("state") in _TERMINAL_STATES:
            continue
        info["path"] = str(d)
        out.append(info)
    return out
