"""``reconfleet demo``: the whole system on one machine, with nothing but the package installed.

What it does, in order (everything on loopback, free ports picked at start):

1. builds the demo scene (``planner.scenes``) and writes its mesh to ``<out>/demo-scene.ply``;
2. writes ``<out>/demo-config.yaml``: fleet id ``demo``, N simulated vehicles at the scene's
   default launch points (``udpin://127.0.0.1:<base+i>``), the daemon's zenoh session listening
   on ``tcp/127.0.0.1:<free port>``, missions under ``<out>/missions``, and planner settings that
   keep the mission short (``DEMO_PLANNER``: at most ``mission_time_budget_s`` of flight; with
   ``--quick`` one round towards two tasks, about a minute of flight);
3. starts ``reconfleet daemon -c <out>/demo-config.yaml`` as a subprocess in its own process
   group (log in ``<out>/daemon.log``; on Linux it also gets SIGTERM if the demo itself dies);
4. starts the simulated PX4-compatible vehicles (``fleet.sim.SimFleet``, threads of this
   process, so they keep flying while the daemon lands them after a Ctrl-C);
5. acts as a ground station over zenoh (``daemon.client.DaemonClient``): ``cmd/plan`` (the daemon
   plans in its worker process), then ``cmd/start``; shows the ``watch`` view (or plain lines
   with ``--no-live``) until the mission ends;
6. builds the report (``daemon.report.build_report``) unless the daemon already wrote it, and
   prints the mission directory, the summary figures and the report paths;
7. stops the daemon (SIGTERM), the vehicles and the client.

Ctrl-C or SIGTERM at any point: the daemon gets SIGTERM (pause, hold, land the fleet, exit: see
daemon.service) while the view keeps showing the fleet coming down; a second Ctrl-C asks the
daemon to land at once; a third kills the daemon's process group. The vehicles stop after the
daemon has exited. No process the demo started outlives it.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from daemon.errors import DaemonError

log = logging.getLogger(__name__)

FLEET_ID = "demo"
#: Planner overrides of the demo (merged over PlannerParams defaults). Planning takes seconds.
DEMO_PLANNER: dict[str, Any] = {"search": {"mission_time_budget_s": 150.0, "max_wall_s": 60.0}}
QUICK_PLANNER: dict[str, Any] = {"search": {"max_rounds": 1, "max_wall_s": 40.0},
                                 "rlm": {"n_tasks_small": 2}}
DAEMON_START_TIMEOUT_S = 60.0
PLAN_TIMEOUT_S = 180.0
FLIGHT_TIMEOUT_S = 600.0
SHUTDOWN_TIMEOUT_S = 180.0


class DemoError(DaemonError):
    """The demo could not run; the reason says which step failed."""


@dataclass
class DemoOptions:
    out_dir: str | Path = "reconfleet-demo"
    live: bool = True
    n_uavs: int = 3
    quick: bool = False
    keep_going: bool = False


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_udp_base(n: int) -> int:
    """A base port with n consecutive free UDP ports on 127.0.0.1."""
    for _ in range(200):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            base = int(s.getsockname()[1])
        if base + n >= 65000:
            continue
        socks: list[socket.socket] = []
        try:
            for i in range(n):
                u = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(u)
                u.bind(("127.0.0.1", base + i))
            return base
        except OSError:
            continue
        finally:
            for u in socks:
                u.close()
    raise DemoError("no free range of UDP ports on 127.0.0.1")


def demo_config(out: Path, n: int, zenoh_port: int, udp_base: int, launch_enu: Any,
                quick: bool) -> dict[str, Any]:
    """The daemon config of the demo (plain data, written as YAML)."""
    return {
        "fleet_id": FLEET_ID,
        "missions_dir": str(out / "missions"),
        "scene": {"source": "demo"},
        "planner": QUICK_PLANNER if quick else DEMO_PLANNER,
        "fleet": {"vehicles": [
            {"id": f"uav{i + 1}", "url": f"udpin://127.0.0.1:{udp_base + i}",
             "system_id": i + 1, "launch_enu_m": [float(x) for x in launch_enu[i]]}
            for i in range(n)]},
        "zenoh": {"listen": [f"tcp/127.0.0.1:{zenoh_port}"]},
        "daemon": {"signal_hold_s": 1.0, "plan_timeout_s": PLAN_TIMEOUT_S},
    }


def _pdeathsig() -> None:  # pragma: no cover - runs in the child before exec
    """Linux: the daemon gets SIGTERM (and lands the fleet) if the demo process dies."""
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG


class DaemonProcess:
    """``reconfleet daemon -c CONFIG`` in its own process group; output to ``log_path``."""

    def __init__(self, config: Path, log_path: Path) -> None:
        self.config = config
        self.log_path = log_path
        self.proc: subprocess.Popen[bytes] | None = None
        self.terms_sent = 0

    def start(self) -> DaemonProcess:
        env = dict(os.environ)
        env.pop("NOTIFY_SOCKET", None)
        with open(self.log_path, "ab") as logf:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "daemon.cli", "-v", "daemon", "-c", str(self.config)],
                cwd=str(self.config.parent), env=env, stdin=subprocess.DEVNULL, stdout=logf,
                stderr=subprocess.STDOUT, start_new_session=True,
                preexec_fn=_pdeathsig if sys.platform.startswith("linux") else None)
        log.info("daemon started, pid %d, log %s", self.proc.pid, self.log_path)
        return self

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def terminate(self) -> None:
        """SIGTERM to the daemon (the first: safe shutdown; the second: land now)."""
        if self.running:
            assert self.proc is not None
            self.terms_sent += 1
            with contextlib.suppress(ProcessLookupError):
                self.proc.send_signal(signal.SIGTERM)

    def kill_group(self) -> None:
        """SIGKILL to the daemon's process group (the daemon and its planning worker)."""
        if self.proc is None:
            return
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        with contextlib.suppress(Exception):
            self.proc.wait(5)

    def reap_group(self) -> None:
        """After the daemon exited: make sure nothing of its group is left (planning worker)."""
        if self.proc is None:
            return
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, signal.SIGKILL)

    def tail(self, n: int = 15) -> str:
        try:
            lines = self.log_path.read_text(errors="replace").splitlines()
        except OSError:
            return ""
        return "\n".join(lines[-n:])


def run_demo(opts: DemoOptions) -> int:
    """Run the demo (see the module doc). Returns the exit status: 0 when the mission landed
    with every capture taken, 1 when it ended otherwise, 130 when interrupted."""
    from daemon.demo_run import DemoRun

    return DemoRun(opts).run()


def write_yaml(path: Path, data: dict[str, Any]) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    os.replace(tmp, path)


def wait_until(cond: Any, timeout_s: float, step_s: float = 0.1) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(step_s)
    return bool(cond())
