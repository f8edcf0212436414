"""Helpers of the operator tests (demo, watch, cmd, report): a pseudo-terminal runner, a tiny
planning worker, daemon configs, and a tiny recorded flight.

Everything real: the daemon in a subprocess (daemon.cli.processes.DaemonProcess), the simulated
fleet (fleet.sim.SimFleet) in threads, real MAVSDK over UDP on 127.0.0.1, real zenoh on loopback.
"""

from __future__ import annotations

import fcntl
import math
import os
import re
import signal
import struct
import subprocess
import sys
import termios
import threading
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from process_helpers import wait_child
from sim_helpers import BUSY_DEADMAN_STALL_S, QUICK_BRISK_SIM, with_vertical_limits

REPO = Path(__file__).resolve().parents[1]
TESTS = Path(__file__).resolve().parent
PY = sys.executable
ANSI = re.compile(r"\x1b(\[[0-9;?]*[ -/]*[@-~]|\][^\x07]*\x07|[@-Z\\-_])")


def tiny_plan(n: int, launch: np.ndarray, side_m: float = 6.0, base_alt_m: float = 4.0,
              stagger_m: float = 2.0, n_captures: int = 2) -> Any:
    """A real Plan: each vehicle flies a small square north of its launch point at its own
    altitude and back, at rest at both ends, with n_captures captures along it."""
    from planner.io import Capture, Plan, VehiclePlan, plan_params_dict
    from planner.params import GeoOrigin, PlannerParams, VehicleLimits
    from planner.traj import min_jerk_through

    limits = VehicleLimits(v_xy_mps=3.0, a_max_mps2=1.5)
    vehicles = []
    for i in range(n):
        start = np.asarray(launch[i], dtype=float) + np.array([0.0, 0.0,
                                                               base_alt_m + i * stagger_m])
        corners = np.array([[0, 0, 0], [0, side_m, 0], [side_m, side_m, 0], [side_m, 0, 0],
                            [0, 0, 0]], dtype=float)
        wps = start + corners
        yaw = np.array([0.0, 0.0, math.pi / 2, math.pi, math.pi])
        traj = min_jerk_through(wps, None, limits=limits, yaw_rad=yaw)
        caps = [Capture(float(t), traj.position(t), float(traj.yaw(t)), -0.5)
                for t in traj.duration_s * (np.arange(n_captures) + 1) / (n_captures + 1)]
        vehicles.append(VehiclePlan(f"uav{i + 1}", np.asarray(launch[i], dtype=float), traj,
                                    caps))
    return Plan(origin=GeoOrigin(), scene_path=None, scene_sha256="0" * 64,
                params=plan_params_dict(PlannerParams()), vehicles=vehicles,
                metrics={"tiny": True}, scene_name="tiny")


def launch_points(n: int, spacing_m: float = 20.0) -> np.ndarray:
    return np.array([[i * spacing_m, -5.0, 0.0] for i in range(n)])


def tiny_plan_worker(req: dict[str, Any]) -> dict[str, Any]:
    """A planning worker (runs in the daemon's planning process): a tiny plan, fast."""
    from daemon.service import report_progress
    from planner.io import write_plan

    report_progress({"round": 1, "coverage": 1.0, "elapsed_s": 0.1, "message": "tiny plan"})
    n = int(req["n_uavs"])
    launch = np.asarray(req["launch_enu_m"]) if req["launch_enu_m"] else launch_points(n)
    plan = tiny_plan(n, launch)
    write_plan(plan, req["out_path"])
    return {"path": req["out_path"], "metrics": {"tiny": True}}


def write_config(tmp: Path, zport: int, udp_base: int, n: int, fleet_id: str = "ops") -> Path:
    cfg = {
        "fleet_id": fleet_id,
        "missions_dir": str(tmp / "missions"),
        "fleet": {"vehicles": [
            {"id": f"uav{i + 1}", "url": f"udpin://127.0.0.1:{udp_base + i}",
             "system_id": i + 1, "launch_enu_m": [float(x) for x in launch_points(n)[i]]}
            for i in range(n)]},
        "flight": {"connect_timeout_s": 15.0, "health_timeout_s": 30.0,
                   "deadman_stall_s": BUSY_DEADMAN_STALL_S},
        "zenoh": {"listen": [f"tcp/127.0.0.1:{zport}"]},
        "daemon": {"signal_hold_s": 0.5, "mission_report": False,  # tested by test_ops_demo
                   "planning_worker": "ops_helpers:tiny_plan_worker"},
    }
    path = tmp / "reconfleet.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def sigint_default() -> None:
    """``preexec_fn`` of the processes a test ends with SIGINT (Ctrl-C): SIGINT back to its
    default, so Python installs its KeyboardInterrupt handler. A test run started in the
    background by a non-interactive shell (``cmd &``, a CI script) inherits SIGINT *ignored*,
    and so would every child: the watch and the demo then ran on after the test's SIGINT."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), str(TESTS), env.get("PYTHONPATH", "")])
    env.pop("NOTIFY_SOCKET", None)
    return env


def sim_fleet(n: int, udp_base: int) -> Any:
    from fleet.sim import SimFleet, sim_specs_for
    from planner.params import GeoOrigin

    # the quick timing profile, climbing and landing briskly (sim_helpers.QUICK_BRISK_SIM)
    specs = with_vertical_limits(sim_specs_for(launch_points(n), GeoOrigin()), QUICK_BRISK_SIM)
    return SimFleet(specs, base_port=udp_base, params=QUICK_BRISK_SIM)


class PtyProcess:
    """A command on a pseudo-terminal of a given size; everything it writes is collected and
    readable as plain text (ANSI control sequences removed)."""

    def __init__(self, argv: list[str], cols: int = 160, rows: int = 48,
                 env: dict[str, str] | None = None, cwd: str | None = None) -> None:
        master, slave = os.openpty()
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", rows, cols, 0, 0))
        e = dict(env or os.environ)
        e.update({"TERM": "xterm-256color", "COLUMNS": str(cols), "LINES": str(rows)})
        e.pop("NO_COLOR", None)
        self.proc = subprocess.Popen(argv, stdin=slave, stdout=slave, stderr=slave, env=e,
                                     cwd=cwd, start_new_session=True, close_fds=True,
                                     preexec_fn=sigint_default)
        os.close(slave)
        self.master = master
        self._buf = bytearray()
        self._lock = threading.Condition()  # notified by the reader at every chunk
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        while True:
            try:
                chunk = os.read(self.master, 65536)
            except OSError:
                return
            if not chunk:
                return
            with self._lock:
                self._buf.extend(chunk)
                self._lock.notify_all()

    @property
    def raw_len(self) -> int:
        with self._lock:
            return len(self._buf)

    def text(self, start: int = 0) -> str:
        with self._lock:
            data = bytes(self._buf[start:])
        return ANSI.sub("", data.decode("utf-8", errors="replace"))

    def wait_text(self, pattern: str, timeout_s: float, start: int = 0) -> bool:
        """Until the output from ``start`` on matches ``pattern``: looked at again at every
        chunk the process writes; False after ``timeout_s`` (a hang guard)."""
        rx = re.compile(pattern)
        with self._lock:
            return self._lock.wait_for(lambda: rx.search(self.text(start)) is not None,
                                       timeout_s)

    def signal(self, sig: int) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            if wait_child(self.proc, 10) is None:  # woken by its exit
                self.proc.kill()
                wait_child(self.proc, 5)
        os.close(self.master)


def fly_tiny_mission(root: Path, n: int = 2) -> Path:
    """Fly a tiny plan with ``reconfleet fly --no-report`` (fleet-fly's command: FleetMission
    and MissionRecorder) on a simulated fleet; returns the mission directory it wrote (the
    report is what the caller tests; fly's own report: tests/test_fly_mission.py)."""
    from daemon.cli.processes import free_udp_base
    from planner.io import write_plan

    base = free_udp_base(n)
    plan = tiny_plan(n, launch_points(n))
    plan_path = write_plan(plan, root / "tiny-plan.json")
    cfg = {"fleet": {"vehicles": [{"id": f"uav{i + 1}", "url": f"udpin://127.0.0.1:{base + i}",
                                   "system_id": i + 1} for i in range(n)]},
           "flight": {"connect_timeout_s": 15.0, "health_timeout_s": 30.0,
                      "deadman_stall_s": BUSY_DEADMAN_STALL_S},
           "missions_dir": str(root / "missions")}
    cfg_path = root / "fly.yaml"
    cfg_path.write_text(yaml.safe_dump(cfg))
    sim = sim_fleet(n, base)
    sim.start()
    try:
        proc = subprocess.run([PY, "-m", "daemon.cli", "fly", str(plan_path), "-c",
                               str(cfg_path), "--no-report"], cwd=root, capture_output=True,
                              text=True, timeout=600, env=child_env())  # a hang guard
    finally:
        sim.stop()
    if proc.returncode != 0:
        raise AssertionError(f"reconfleet fly failed ({proc.returncode}): {proc.stderr[-3000:]}")
    (mdir,) = list((root / "missions").iterdir())
    return mdir
