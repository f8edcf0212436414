"""Helpers of the fleet-sim tests: free UDP ports, a steppable autopilot, MAVSDK connections."""

from __future__ import annotations

import asyncio
import collections
import contextlib
import dataclasses
import fcntl
import itertools
import os
import socket
import tempfile
from collections.abc import AsyncGenerator, Awaitable, Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from fleet.params import SimParams
from fleet.sim import Autopilot, ParamStore, Setpoint, SimFleet, SimVehicleSpec
from fleet.sim.profiles import QUICK_CLIMB_MPS, QUICK_LAND_MPS

#: hang guards (the ``timeout_s`` of the waits below, of fly_helpers.wait_for and of the flight
#: tests' process waits) are this many times what an idle machine needs: two busy loops beside
#: the suite stretch every wall-clock step, and a wait that succeeds returns at once, so a
#: generous guard costs a passing test nothing (timing figures live in bench/, not in tests)
GUARD_SCALE = 5.0
#: the dead-man's event-loop stall threshold of the real-time flights whose subject is not the
#: dead-man (tests/test_fly_faults.py, test_fly_freeze.py test it): beside two busy loops the
#: fly process's loop stalled 0.9 and 2.2 s, and a dead-man pause waits for an operator that
#: these tests do not play (the dead-man thread streams fresh setpoints meanwhile)
BUSY_DEADMAN_STALL_S = 5.0

#: the real-time flights whose subject is neither the takeoff nor the landing (nor PX4's speed
#: profiles) climb and land faster than PX4's defaults allow: the vehicles' vertical speed
#: limits are raised within PX4's ranges (MPC_Z_VEL_MAX_UP 0.5-8 m/s, default 3;
#: MPC_Z_VEL_MAX_DN 0.5-4 m/s, default 1.5: PX4 parameters of the simulated vehicles, as a
#: config would set them) and the quick profile's takeoff and landing fly at them
#: (SimParams.climb_mps / land_mps): a 16 m takeoff and landing take ~7 s less
PX4_Z_VEL_MAX_UP_MPS = QUICK_CLIMB_MPS  # PX4's defaults (fleet.sim.params)
PX4_Z_VEL_MAX_DN_MPS = QUICK_LAND_MPS
BRISK_CLIMB_MPS = 5.0
BRISK_LAND_MPS = 3.0
QUICK_BRISK_SIM = SimParams(timing_profile="quick", climb_mps=BRISK_CLIMB_MPS,
                            land_mps=BRISK_LAND_MPS)


def with_vertical_limits(specs: list[SimVehicleSpec], params: SimParams) -> list[SimVehicleSpec]:
    """``specs`` with PX4's vertical speed limits raised to ``params``' climb_mps / land_mps
    (those set), so the dynamics let the vehicles climb and land at those rates."""
    limits: dict[str, float] = {}
    if params.climb_mps is not None:
        limits["MPC_Z_VEL_MAX_UP"] = max(params.climb_mps, PX4_Z_VEL_MAX_UP_MPS)
    if params.land_mps is not None:
        limits["MPC_Z_VEL_MAX_DN"] = max(params.land_mps, PX4_Z_VEL_MAX_DN_MPS)
    return [dataclasses.replace(s, params={**limits, **s.params}) for s in specs]


#: the UDP ports handed out to the simulated-fleet tests: a range no PX4 SITL instance sends to
#: or listens on (tests/px4_helpers.px4_sitl_fixed_ports: 13030-19549 for instances 0-99), below
#: the daemon's simulated vehicles (daemon.cli.processes.UDP_RANGE, 29000-32700) and Linux's
#: ephemeral range. A port PX4 only sends to is bound by nobody, so no bind check can see it
#: (the ports it listens on are seen: bound on the wildcard address; a PX4 instance started
#: after the check can still take one), hence a disjoint range: the old one (15540-29000) held
#: PX4 instance k's
#: SIH-display port 19410 + k, and a simulated-fleet test that drew base 19430 while
#: test_fly_px4 flew PX4 instances 20-22 heard those three autopilots (system ids 1-3, the same
#: as its simulated vehicles) and MAVSDK sent them its commands: a CI run's PX4 vehicle left
#: OFFBOARD for TAKEOFF in the middle of an abort (reproduced beside PX4 SIH: the foreign
#: mission's commands in PX4's ULog; the ranges are checked in tests/test_sim_ports.py)
SIM_PORT_RANGE = (20000, 29000)
_PORT_STEP = 10
_calls = itertools.count()
_offset = (os.getpid() % 400) * 20  # parallel workers start apart


def free_base_port(n: int = 3) -> int:
    """A base port with n free consecutive UDP ports on 127.0.0.1, in ``SIM_PORT_RANGE``
    (base + n within it); successive calls walk the range from this process's offset, wrapping
    around. Free: no socket bound to the port on any address (``_ports_free``: /proc/net/udp,
as PX4 binds on the wildcard address)."""
    lo, hi = SIM_PORT_RANGE
    span = hi - lo - n
    if span <= 0:
        raise ValueError(f"{n} ports do not fit in {SIM_PORT_RANGE}")
    for _ in range(span // _PORT_STEP + 1):
        base = lo + (_offset + _PORT_STEP * next(_calls)) % span
        if _ports_free(base, n) and reserve_ports(base, n):
            return base
    raise RuntimeError("no free UDP ports")


#: where the test processes reserve the simulated fleets' ports across processes: one lock
#: file per port, flock'ed by the process that drew it (released by the kernel when it exits,
#: so nothing goes stale). Why: a simulated fleet sends to its client's ports, which nobody
#: binds until the fly process under test connects, so two xdist workers could draw the same
#: base in that window; a CI run's test_fly_freeze then heard two autopilots per system id (the
#: other worker's armed vehicles) and its preflight refused
PORT_LOCK_DIR = Path(tempfile.gettempdir()) / "reconfleet-sim-ports"
#: a process keeps the locks of its last this many draws (a test draws a few; the tests of one
#: worker run one after another): older draws are released, or five workers' draws over the
#: suite would fill the range (a CI run: "no free UDP ports")
HELD_DRAWS_PER_PROCESS = 16
_port_locks: dict[Path, int] = {}  # lock file -> the fd of it this process holds
_draws: collections.deque[list[Path]] = collections.deque()  # the held draws, oldest first


def reserve_ports(base: int, n: int, lock_dir: Path | None = None) -> bool:
    """Reserve base..base+n-1 for this process against every other process that reserves
    through ``lock_dir`` (default ``PORT_LOCK_DIR``); False, holding none of them, when another
    process holds one. A port this process holds already stays its own; the locks of draws
    older than the last ``HELD_DRAWS_PER_PROCESS`` are released."""
    lock_dir = PORT_LOCK_DIR if lock_dir is None else lock_dir
    lock_dir.mkdir(parents=True, exist_ok=True)
    paths = [lock_dir / f"{port}.lock" for port in range(base, base + n)]
    got: list[Path] = []
    for path in paths:
        if path in _port_locks:
            continue
        fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            for p in got:
                os.close(_port_locks.pop(p))  # closing the fd releases its lock
            return False
        _port_locks[path] = fd
        got.append(path)
    for draw in _draws:  # a port drawn again belongs to this, the newest draw
        draw[:] = [p for p in draw if p not in paths]
    _draws.append(paths)
    while len(_draws) > HELD_DRAWS_PER_PROCESS:
        for p in _draws.popleft():
            os.close(_port_locks.pop(p))
    return True


#: the kernel's tables of bound UDP sockets (IPv4, IPv6): local_address "HEXIP:HEXPORT"
PROC_NET_UDP = (Path("/proc/net/udp"), Path("/proc/net/udp6"))


def udp_ports_bound(tables: Sequence[Path] = PROC_NET_UDP) -> set[int] | None:
    """Every UDP port a socket of this network namespace is bound to, on any address
    (127.0.0.1, 0.0.0.0 as PX4 binds, ::), read from ``tables``; None when none of them can
    be read (no /proc: the caller probes by binding instead)."""
    ports: set[int] = set()
    read = False
    for table in tables:
        try:
            lines = table.read_text().splitlines()[1:]
        except OSError:
            continue
        read = True
        for line in lines:
            fields = line.split()
            if len(fields) > 1 and ":" in fields[1]:
                ports.add(int(fields[1].rsplit(":", 1)[1], 16))
    return ports if read else None


def _ports_free(base: int, n: int, tables: Sequence[Path] = PROC_NET_UDP) -> bool:
    """No socket is bound to any of base..base+n-1 (read from /proc/net/udp and udp6, which
    bind nothing; where /proc is absent, by binding each port on 127.0.0.1 and on the wildcard
    address for a moment)."""
    bound = udp_ports_bound(tables)
    if bound is not None:
        return not any(base + i in bound for i in range(n))
    return _ports_bindable(base, n)


def _ports_bindable(base: int, n: int) -> bool:
    socks = []
    try:
        for i in range(n):
            for addr in ("127.0.0.1", "0.0.0.0"):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind((addr, base + i))
                s.close()
        return True
    except OSError:
        return False
    finally:
        for s in socks:
            s.close()


T = TypeVar("T")

QUIET = SimParams(timing_profile="fast", boot_s=0.5, gps_noise_m=0.0, gust_std_mps2=0.0)


def make_autopilot(params: SimParams = QUIET, seed: int = 0,
                   overrides: dict[str, float] | None = None) -> tuple[Autopilot, list[str]]:
    texts: list[str] = []
    ap = Autopilot(params, ParamStore(overrides), seed, lambda sev, t: texts.append(t))
    return ap, texts


def run(ap: Autopilot, seconds: float, sp: Setpoint | None = None) -> None:
    """Step the autopilot; with ``sp``, stream it as offboard setpoints at 20 Hz."""
    dt = 1.0 / ap.params.physics_rate_hz
    n = round(seconds / dt)
    every = max(1, round(0.05 / dt))
    for k in range(n):
        if sp is not None and k % every == 0:
            ap.on_setpoint(sp)
        ap.step(dt)


def pos_sp(n: float, e: float, d: float, yaw: float = 0.0) -> Setpoint:
    return Setpoint(pos_ned=np.array([n, e, d]), yaw_rad=yaw)


def airborne(ap: Autopilot, alt_m: float = 3.0) -> None:
    """Boot, arm, take off to alt_m and wait for LOITER."""
    run(ap, ap.params.boot_s + 0.1)
    assert ap.arm(True) == 0
    ap.store.set("MIS_TAKEOFF_ALT", alt_m)
    assert ap.takeoff(float("nan"), 0.0) == 0
    run(ap, 2.5 + alt_m / 1.5)


async def connect(base_port: int, n: int, timeout_s: float = 10.0) -> tuple[Any, dict[int, Any]]:
    """A GROUND_STATION Mavsdk listening on base..base+n-1; returns (mavsdk, {sysid: System}).
    Waits on MAVSDK's new-system events (``Mavsdk.on_new_system``, subscribed before the links
    are added, so no discovery is missed); ``timeout_s``: what discovery takes on an idle
    machine, generously; the hang guard is ``GUARD_SCALE`` times it (as in ``wait_for``)."""
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk

    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    by_id: dict[int, Any] = {}
    try:
        async with asyncio.timeout(GUARD_SCALE * timeout_s):
            await _discover(m, base_port, n, by_id)
        return m, by_id
    except TimeoutError:
        m.destroy()
        raise TimeoutError(f"only {len(by_id)} of {n} systems discovered") from None
    except BaseException:
        m.destroy()  # never leave a Mavsdk to the garbage collector (it can abort the process)
        raise


async def _discover(m: Any, base_port: int, n: int, by_id: dict[int, Any]) -> None:
    """Add the n links and fill ``by_id`` on each new-system event until it has n systems."""
    discoveries = m.on_new_system()
    # the generator's first step subscribes, then waits for a discovery (later ones queue up)
    next_discovery = asyncio.ensure_future(anext(discoveries))
    try:
        await asyncio.sleep(0)
        for i in range(n):
            await m.add_any_connection(f"udpin://127.0.0.1:{base_port + i}")
        while True:
            by_id.clear()
            by_id.update({await s.get_system_id(): s for s in await m.get_systems()})
            if len(by_id) >= n:
                return
            await next_discovery
            next_discovery = asyncio.ensure_future(anext(discoveries))
    finally:
        next_discovery.cancel()  # ends the generator, which unsubscribes
        with contextlib.suppress(asyncio.CancelledError, StopAsyncIteration):
            await next_discovery
        await discoveries.aclose()


async def until(stream: AsyncGenerator[T, None], pred: Callable[[T], bool], timeout_s: float,
                what: str, current: Callable[[], Awaitable[T]] | None = None) -> T:
    """The first update of the subscription ``stream`` (a MAVSDK ``subscribe_*`` generator:
    what the vehicle sends) for which ``pred`` holds, or the present value ``await current()``
    when it already does (read after subscribing, so no update is missed). The subscription is
    released on return. AssertionError naming ``what`` after ``GUARD_SCALE * timeout_s``
    (``timeout_s``: what an idle machine needs, generously)."""
    last: object = None
    nxt = asyncio.ensure_future(anext(stream))
    try:
        async with asyncio.timeout(GUARD_SCALE * timeout_s):
            await asyncio.sleep(0)  # the generator's first step subscribes
            if current is not None:
                value = await current()
                last = value
                if pred(value):
                    return value
            while True:
                item = await nxt
                last = item
                if pred(item):
                    return item
                nxt = asyncio.ensure_future(anext(stream))
    except TimeoutError:
        raise AssertionError(f"timed out waiting for {what} (last: {last!r})") from None
    finally:
        nxt.cancel()  # ends the generator, which unsubscribes
        with contextlib.suppress(asyncio.CancelledError, StopAsyncIteration):
            await nxt
        await stream.aclose()


async def wait_for(fleet: SimFleet, pred: Callable[[], bool], timeout_s: float,
                   what: str) -> None:
    """Until ``pred()`` holds for the simulator's own state (its clock, its link counters: what
    MAVLink does not report; what the vehicle reports is awaited with ``until``): re-checked
    after every pass of a vehicle thread (``SimFleet.wait_until``, in a worker thread, so the
    event loop and MAVSDK run meanwhile). AssertionError naming ``what`` after
    ``GUARD_SCALE * timeout_s`` (``timeout_s``: what an idle machine needs, generously)."""
    if not await asyncio.to_thread(fleet.wait_until, pred, GUARD_SCALE * timeout_s):
        raise AssertionError(f"timed out waiting for {what}")


async def sim_seconds(fleet: SimFleet, vehicle: int | str, seconds: float) -> None:
    """Until ``seconds`` of the simulated vehicle's own time passed (an observation window on
    the simulator's clock: a loaded machine stretches it in wall time, not in vehicle time)."""
    v = fleet.vehicle(vehicle)
    t_end_s = v.t + seconds
    await wait_for(fleet, lambda: v.t >= t_end_s, 10.0 + 2.0 * seconds,
                   f"{seconds} s of {v.id}'s simulated time")
