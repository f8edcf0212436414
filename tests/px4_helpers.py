"""Real PX4 SITL (SIH) for tests and benches: start N instances with per-vehicle homes through
the build's ``sih_start.sh`` (or ``deploy/px4-sitl-fleet.sh``'s conventions), wait until every
instance is up, and stop exactly those pids.

The build is ``PX4_BUILD_DIR`` (a ``px4_sitl_default`` build folder, or ``shared/px4-sih``). The
private instance numbers and ports (``instance_base``, ``api_port_base``) keep a test off a
developer's fleet on 14540+.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

from process_helpers import KILL_GUARD_S, wait_gone

from fleet.link import FleetConfig, VehicleConfig
from fleet.sim import sim_specs_for
from planner.io import Plan

ROOT = Path(__file__).resolve().parents[1]
log = logging.getLogger(__name__)


#: env vars that move the suite's PX4 instances and API ports (so that a second run of the px4
#: tests beside the suite, e.g. a developer's, does not collide with it); defaults per module
INSTANCE_BASE_ENV = "RECONFLEET_PX4_INSTANCE_BASE"
API_PORT_BASE_ENV = "RECONFLEET_PX4_API_PORT_BASE"


#: how far apart the PX4 instance numbers and API ports of two pytest-xdist workers are: each
#: worker's px4 modules take their ranges shifted by ``worker index * stride`` (worker gw0 keeps
#: the defaults), so ``pytest -m px4 -n 2`` without ``--dist loadgroup`` (a module's tests on two
#: workers, each booting its own rig) never puts two rigs on one instance's lock files and
#: ports. A module uses up to 6 instances and its API ports base..base+45 (PX4 listens on
#: base+40+i); 200 ports keep clear of every PX4 instance's fixed ports (px4_sitl_fixed_ports)
WORKER_INSTANCE_STRIDE = 40
WORKER_PORT_STRIDE = 200


def xdist_worker_index() -> int:
    """This pytest-xdist worker's number (``PYTEST_XDIST_WORKER`` "gw3" -> 3); 0 outside xdist."""
    w = os.environ.get("PYTEST_XDIST_WORKER", "")
    return int(w[2:]) if w.startswith("gw") and w[2:].isdigit() else 0


def px4_instance_base(default: int, offset: int = 0) -> int:
    """The first PX4 instance number of a test module: ``$RECONFLEET_PX4_INSTANCE_BASE`` +
    ``offset`` when that is set (modules that may run at the same time take disjoint offsets),
    else ``default``; shifted by ``WORKER_INSTANCE_STRIDE`` per xdist worker."""
    env = os.environ.get(INSTANCE_BASE_ENV)
    base = int(env) + offset if env else default
    return base + WORKER_INSTANCE_STRIDE * xdist_worker_index()


def px4_api_port_base(default: int, offset: int = 0) -> int:
    """The first API (MAVLink) UDP port of a test module: ``$RECONFLEET_PX4_API_PORT_BASE`` +
    ``offset`` when set, else ``default``; shifted by ``WORKER_PORT_STRIDE`` per xdist worker."""
    env = os.environ.get(API_PORT_BASE_ENV)
    base = int(env) + offset if env else default
    return base + WORKER_PORT_STRIDE * xdist_worker_index()


def px4_sitl_fixed_ports(k: int) -> set[int]:
    """The UDP ports PX4 SITL instance ``k`` uses whatever its API port (its ROMFS's
    px4-rc.mavlink): it listens on the wildcard address on 18570 + k (GCS link), 14280 + k
    (payload), 13030 + k (gimbal), 19450 + k (SIH display) and 14580 + k (the standard API
    link), and sends to 14550, 14030 + k, 13280 + k, 19410 + k and 14540 + k. A socket of
    another test on a port PX4 sends to hears that autopilot; one on a port it listens on takes
    its traffic."""
    return {18570 + k, 14280 + k, 13030 + k, 19450 + k, 14580 + k,
            14550, 14030 + k, 13280 + k, 19410 + k, 14540 + k, 14549}


def px4_build_dir() -> Path | None:
    d = os.environ.get("PX4_BUILD_DIR")
    return Path(d).resolve() if d else None


def usable_build(build: Path, scratch: Path) -> Path:
    """``build``, or a shadow of it under ``scratch`` when its ``bin/px4-*`` module clients are
    not executable links to ``px4`` (a copy that turned the symlinks into small text files,
    as in shared/px4-sih: PX4's startup scripts then fail with "px4-param: Permission denied"
    and "no autostart file found")."""
    clients = sorted((build / "bin").glob("px4-*"))
    broken = [c for c in clients if not c.name.endswith(".sh") and not os.access(c, os.X_OK)]
    if not broken:
        return build
    shadow = scratch / "px4-build"
    (shadow / "bin").mkdir(parents=True, exist_ok=True)
    for src, name in [(build / "bin" / "px4", "px4"), (build / "etc", None)]:
        dst = shadow / "bin" / "px4" if name else shadow / "etc"
        if not dst.is_symlink():
            dst.symlink_to(src)
    for c in clients:
        dst = shadow / "bin" / c.name
        if dst.is_symlink():
            continue
        if c in broken:
            dst.symlink_to("px4")
        else:
            dst.symlink_to(c)
    return shadow


def _argv(pid: int) -> list[bytes]:
    """The command line of ``pid``; empty when it is gone (or a zombie)."""
    try:
        raw = Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return []
    return raw.split(b"\0") if raw else []


def px4_instances_running(instances: range) -> dict[int, int]:
    """The running PX4 processes (``bin/px4 -i K ...``, as sih_start.sh starts them) whose
    instance number K is in ``instances``: {pid: K}."""
    found: dict[int, int] = {}
    for proc in Path("/proc").iterdir():
        argv = _argv(int(proc.name)) if proc.name.isdigit() else []
        if not argv or not argv[0].endswith(b"bin/px4") or b"-i" not in argv[:-1]:
            continue
        arg = argv[argv.index(b"-i") + 1]
        if arg.isdigit() and int(arg) in instances:
            found[int(proc.name)] = int(arg)
    return found


def stop_leftover_px4(instances: range) -> list[int]:
    """SIGKILL the PX4 processes left on ``instances`` by a run that was killed before its
    fixtures' ``finally`` (a killed xdist worker never reaches it; the leftovers keep the
    instance's ports and would answer the next run's MAVSDK in its place), and wait until they
    are gone. -> their pids (logged as a WARNING). A live run on the same instance numbers
    could not share their ports anyway."""
    left = px4_instances_running(instances)
    for pid, k in left.items():
        log.warning("PX4 instance %d (pid %d) left by an earlier run: killed", k, pid)
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    if left and not wait_gone(left, KILL_GUARD_S):
        raise RuntimeError(f"PX4 left on instances {sorted(left.values())} still runs after "
                           f"SIGKILL: pids {sorted(left)}")
    return sorted(left)


def homes_for(plan: Plan) -> str:
    """``HOMES`` for sih_start.sh: each vehicle's launch point in geodetic coordinates (the homes
    ``reconfleet sim`` uses), so the preflight's home check passes."""
    import numpy as np
    launch = np.array([v.launch_enu for v in plan.vehicles])
    specs = sim_specs_for(launch, plan.origin)
    return ";".join(f"{s.home.lat:.9f},{s.home.lon:.9f},{s.home.alt:.3f}" for s in specs)


@dataclass
class Px4Fleet:
    """N PX4 SIH instances started by ``sih_start.sh`` (stop() stops exactly their pids)."""

    build: Path
    run_dir: Path
    n: int
    instance_base: int
    api_port_base: int
    homes: str
    params: str = ""
    speed_factor: float | None = None
    pids: list[int] = field(default_factory=list)

    def _script(self, name: str) -> Path:
        """sih_start.sh / sih_stop.sh: the build's own, else shared/px4-sih's beside the repo
        (they take any SITL build through PX4_BUILD_DIR)."""
        for d in (self.build, ROOT.parent / "shared" / "px4-sih", ROOT.parents[1] / "shared"
                  / "px4-sih"):
            if (d / name).exists():
                return d / name
        raise FileNotFoundError(f"no {name} in {self.build} or shared/px4-sih")

    def start(self) -> Px4Fleet:
        stop_leftover_px4(range(self.instance_base, self.instance_base + self.n))
        build = usable_build(self.build, self.run_dir)
        env = {**os.environ, "RUN_DIR": str(self.run_dir), "PX4_BUILD_DIR": str(build),
               "INSTANCE_BASE": str(self.instance_base),
               "API_PORT_BASE": str(self.api_port_base), "HOMES": self.homes, "CLEAN": "1",
               "PX4_PARAMS": self.params}
        if self.speed_factor is not None:
            env["PX4_SIM_SPEED_FACTOR"] = f"{self.speed_factor:g}"
        subprocess.run(["bash", str(self._script("sih_start.sh")), str(self.n)], env=env,
                       check=True, capture_output=True, text=True, timeout=30)
        self.pids = [int(p) for p in (self.run_dir / "pids").read_text().split()]
        return self

    @staticmethod
    def is_px4(pid: int) -> bool:
        """``pid`` still runs PX4 (a zombie or a reused pid does not)."""
        return any(b"bin/px4" in a for a in _argv(pid))

    def running(self) -> bool:
        return all(self.is_px4(p) for p in self.pids)

    def alive_pids(self) -> list[int]:
        return [p for p in self.pids if self.is_px4(p)]

    def stop(self) -> None:
        if not (self.run_dir / "pids").exists():
            return
        subprocess.run(["bash", str(self._script("sih_stop.sh"))],
                       env={**os.environ, "RUN_DIR": str(self.run_dir)},
                       capture_output=True, text=True, timeout=30)

    def fleet(self, has_camera: bool = False) -> FleetConfig:
        return FleetConfig(vehicles=[
            VehicleConfig(id=f"uav{i + 1}", url=f"udpin://127.0.0.1:{self.api_port_base + i}",
                          system_id=i + 1, has_camera=has_camera) for i in range(self.n)])

    def log(self, i: int) -> str:
        p = self.run_dir / f"instance_{self.instance_base + i}" / "out.log"
        return p.read_text(errors="replace") if p.exists() else ""

