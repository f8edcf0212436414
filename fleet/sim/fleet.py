"""SimFleet: runs simulated PX4 vehicles in their own threads, outside any asyncio loop.

Each vehicle has one thread that waits on its socket with a deadline (select), handles what
arrived, and steps the physics with a fixed step (SimParams.physics_rate_hz) until it has caught
up with the injected clock (``clock() * speed``). A stalled asyncio loop in the ground code does
not stall the vehicles. Catching up runs at most ``MAX_CATCHUP_S`` of physics between two socket
services; a thread more than ``MAX_LAG_S`` behind (a starved machine) skips ahead.

Determinism: every vehicle's noise comes from ``SeedSequence([seed, system_id])``; given the same
sequence of received messages per physics step the trajectory is the same (real-time scheduling
decides which step a datagram lands in).

Waiting on the simulated vehicles' own state (their mode, their clock, what they received):
``wait_until(pred, timeout_s)`` re-checks ``pred`` after every pass of a vehicle thread (its
physics steps, its faults, its socket service); ``passes`` counts those passes. Nothing needs to
sleep in a loop to look again.
"""

from __future__ import annotations

import dataclasses
import logging
import select
import threading
import time
from collections.abc import Callable, Iterable, Sequence

import numpy as np

from fleet.errors import FleetError
from fleet.params import SimParams
from fleet.sim.faults import FLEET_KINDS, FaultSpec
from fleet.sim.vehicle import SimVehicle
from fleet.sim.vehicle_core import SimVehicleSpec
from planner.frames import enu_to_geodetic
from planner.params import GeoOrigin

log = logging.getLogger(__name__)

MAX_CATCHUP_S = 0.25  # physics run between two socket services at most
MAX_LAG_S = 2.0  # further behind the clock than this: skip ahead (a starved machine)


def sim_specs_for(launch_enu: np.ndarray, origin: GeoOrigin,
                  yaw_rad: float = 0.0) -> list[SimVehicleSpec]:
    """One spec per launch point: instance i gets system id i+1 and id ``uav{i+1}``.

    launch_enu: (n, 3) float, metres, plan ENU from ``origin``; each home is the launch point's
    geodetic position (through planner.frames).
    """
    pts = np.asarray(launch_enu, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or not 1 <= len(pts) <= 9:
        raise FleetError(f"launch points must be an (n, 3) array with 1..9 rows, got {pts.shape}")
    lla = enu_to_geodetic(pts, origin)
    return [SimVehicleSpec(system_id=i + 1, home=GeoOrigin(lat=float(g[0]), lon=float(g[1]),
                                                           alt=float(g[2])),
                           vehicle_id=f"uav{i + 1}", yaw_rad=yaw_rad)
            for i, g in enumerate(lla)]


class SimFleet:
    """Simulated PX4-compatible vehicles; instance i sends to 127.0.0.1:(base_port + i).

    bind_base_port: None binds ephemeral ports (safe for parallel tests); a number binds
    bind_base_port + i like PX4 SITL (14580 + i), falling back to ephemeral if busy.
    ``twins``: the second autopilots the ``duplicate`` faults start (fleet.sim.faults), each on
    a thread of its own, on an ephemeral port; kept after stop() like ``vehicles``.
    """

    def __init__(self, specs: Sequence[SimVehicleSpec], base_port: int = 14540, seed: int = 0,
                 params: SimParams | None = None, clock: Callable[[], float] = time.monotonic,
                 speed: float = 1.0, bind_base_port: int | None = None,
                 faults: Iterable[FaultSpec] = ()) -> None:
        if not specs:
            raise FleetError("a simulated fleet needs at least one vehicle")
        ids = [s.system_id for s in specs]
        if len(set(ids)) != len(ids):
            raise FleetError(f"duplicate system ids in the simulated fleet: {ids}")
        if len({s.id for s in specs}) != len(specs):
            raise FleetError("duplicate vehicle ids in the simulated fleet")
        if speed <= 0:
            raise FleetError(f"speed must be > 0, got {speed}")
        self.specs = list(specs)
        self.base_port = base_port
        self.seed = seed
        self.params = params or SimParams()
        self.clock = clock
        self.speed = speed
        self.bind_base_port = bind_base_port
        self._faults = list(faults)
        self.vehicles: list[SimVehicle] = []
        self._threads: list[threading.Thread] = []
        self._stop = threading.Event()
        self._passed = threading.Condition()  # notified after every vehicle thread's pass
        self._passes = 0
        self._thread_errors: list[BaseException] = []
        self.twins: list[SimVehicle] = []  # the "duplicate" faults' second autopilots
        self._twin_lock = threading.Lock()
        known = {s.id for s in specs} | {str(s.system_id) for s in specs}
        for f in self._faults:
            if f.vehicle not in known:
                raise FleetError(f"fault {f.kind} names unknown vehicle {f.vehicle!r}")

    # ------------------------------------------------------------------ lifetime
    def start(self) -> SimFleet:
        if self._threads:
            raise FleetError("simulated fleet already started")
        self._stop.clear()
        self.vehicles = []  # (kept after stop() for post-mortem true_state())
        self.twins = []
        try:
            for i, spec in enumerate(self.specs):
                seed = int(np.random.SeedSequence([self.seed, spec.system_id]).generate_state(1)[0])
                bind = 0 if self.bind_base_port is None else self.bind_base_port + i
                self.vehicles.append(SimVehicle(spec, i, self.base_port, seed, self.params, bind))
        except BaseException:
            for v in self.vehicles:
                v.close()
            self.vehicles.clear()
            raise
        for v in self.vehicles:
            faults = [f for f in self._faults if f.matches(v.id, v.system_id)]
            th = threading.Thread(target=self._run, args=(v, faults), name=f"sim-{v.id}",
                                  daemon=True)
            self._threads.append(th)
            th.start()
        log.info("simulated fleet started: %s", ", ".join(
            f"{v.id} sysid {v.system_id} -> 127.0.0.1:{v.port}" for v in self.vehicles))
        return self

    def stop(self) -> None:
        with self._twin_lock:  # no twin spawns after this (fleet.sim.fleet._spawn_twin)
            self._stop.set()
            threads, self._threads = self._threads, []
        for th in threads:
            th.join(timeout=5.0)
        for v in [*self.vehicles, *self.twins]:
            v.close()
        log.info("simulated fleet stopped")

    def __enter__(self) -> SimFleet:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def errors(self) -> list[BaseException]:
        """Unexpected simulator errors: dead vehicle threads and failed message handlers."""
        return [*self._thread_errors, *(e for v in self.vehicles for e in v.errors)]

    @property
    def running(self) -> bool:
        return bool(self._threads) and not self._stop.is_set()

    def vehicle(self, key: int | str) -> SimVehicle:
        """A vehicle by system id (int) or vehicle id (``"uav2"``); valid after start()."""
        for v in self.vehicles:
            if v.system_id == key or v.id == key:
                return v
        raise FleetError(f"no simulated vehicle {key!r}")

    def start_duplicate(self, spec: FaultSpec) -> None:
        """A ``duplicate`` fault now, whatever its AT (a test that needs the second autopilot
        to start at a point of the mission rather than of simulated time): the twin boots now
        (its clock from 0) on the vehicle's ground port."""
        if spec.kind != "duplicate":
            raise FleetError(f"not a duplicate fault: {spec.kind}")
        v = next((v for v in self.vehicles if spec.matches(v.id, v.system_id)), None)
        if v is None:
            raise FleetError(f"no simulated vehicle {spec.vehicle!r}")
        self._spawn_twin(v, spec)

    def wait(self, timeout_s: float | None = None) -> bool:
        """Block until stop() is called (or the timeout passes); True if stopped."""
        return self._stop.wait(timeout_s)

    @property
    def passes(self) -> int:
        """Passes of the vehicle threads so far (each: physics steps, faults, socket service)."""
        return self._passes

    def wait_until(self, pred: Callable[[], bool], timeout_s: float) -> bool:
        """Block until ``pred()`` (True) or ``timeout_s`` of the real clock passed (False).
        ``pred`` is checked now and after every pass of any vehicle thread, in the caller's
        thread (it may read ``true_state()``; it must not wait on the simulator). From an
        event loop: ``await asyncio.to_thread(fleet.wait_until, pred, timeout_s)``."""
        with self._passed:
            return self._passed.wait_for(pred, timeout_s)

    def _pass_done(self) -> None:
        with self._passed:
            self._passes += 1
            self._passed.notify_all()

    def _spawn_twin(self, v: SimVehicle, f: FaultSpec) -> None:
        """The ``duplicate`` fault: a second autopilot with ``v``'s system id, booting now at
        a home ``f.offset_en_m()`` from ``v``'s, sending to ``v``'s ground port, on its own
        thread (fleet.sim.faults)."""
        east_m, north_m = f.offset_en_m()
        home = enu_to_geodetic(np.array([east_m, north_m, 0.0]), v.spec.home)
        spec = dataclasses.replace(
            v.spec, home=GeoOrigin(lat=float(home[0]), lon=float(home[1]), alt=float(home[2])),
            target_port=v.port, has_camera=False)
        seed = int(np.random.SeedSequence([self.seed, v.system_id, len(self.twins) + 1])
                   .generate_state(1)[0])
        twin = SimVehicle(spec, 0, self.base_port, seed, self.params)
        th = threading.Thread(target=self._run, args=(twin, []), name=f"sim-{v.id}-twin",
                              daemon=True)
        with self._twin_lock:
            if self._stop.is_set():
                twin.close()
                return
            self.twins.append(twin)
            self._threads.append(th)
        th.start()
        log.warning("%s: a second autopilot with system id %d sends to 127.0.0.1:%d from %.0f m "
                    "east, %.0f m north of its home", v.id, v.system_id, v.port, east_m, north_m)

    # ------------------------------------------------------------------ the loop
    def _run(self, v: SimVehicle, faults: list[FaultSpec]) -> None:
        dt = 1.0 / self.params.physics_rate_hz
        pending = sorted(faults, key=lambda f: f.at_s)
        t0 = self.clock()
        steps = 0
        max_steps = max(1, int(MAX_CATCHUP_S / dt))
        max_lag = max(max_steps, int(MAX_LAG_S / dt))
        try:
            while not self._stop.is_set():
                target = int((self.clock() - t0) * self.speed / dt)
                behind = target - steps
                if behind > max_lag:
                    log.warning("%s: %.1f s of physics behind the clock, skipping ahead", v.id,
                                behind * dt)
                    steps = target - max_steps
                    behind = max_steps
                for _ in range(min(behind, max_steps)):  # then service the socket again
                    v.step(dt)
                    steps += 1
                while pending and v.t >= pending[0].at_s:
                    f = pending.pop(0)
                    log.warning("%s: fault %s %s at t=%.1f s", v.id, f.kind, f.arg, v.t)
                    if f.kind in FLEET_KINDS:
                        self._spawn_twin(v, f)
                    else:
                        f.apply(v)
                v.service()
                self._pass_done()
                wake = t0 + (steps + 1) * dt / self.speed
                timeout = max(0.0, wake - self.clock())
                if timeout > 0:
                    select.select([v.link.fileno()], [], [], timeout)
        except BaseException as err:  # a vehicle thread must not die silently
            log.exception("%s: simulator thread failed", v.id)
            self._thread_errors.append(err)
