"""The simulated autopilot of fleet.sim inside the ground process: ``InProcessVehicle`` (one
vehicle: the same ``Autopilot``, parameters, battery, environment and fault injection as a
``SimVehicle``, without its UDP link) and ``InProcessFleet`` (the vehicles, stepped from one
``TimeSource``).

``InProcessFleet.run()`` is a coroutine on the ground's own event loop: every physics step
(``SimParams.physics_rate_hz``) it sleeps until the step's time on the injected ``TimeSource``,
steps every vehicle, applies the faults that are due (``FaultSpec``, vehicle time since boot as
with ``SimFleet``) and lets each connected link (fleet.sim.inprocess) deliver what is due. With a
``fleet.stream.virtual_time.VirtualTime`` a mission of minutes takes the CPU time of its work.
After an injected loop stall (``VirtualTime.stall``) the steps missed are caught up, each served
as MAVSDK's thread would have served it meanwhile (setpoint re-send, telemetry).

The fault methods have ``SimVehicle``'s names and meaning (``FaultSpec.apply`` works on both);
times are seconds of simulated time.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
from collections.abc import AsyncIterator, Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from fleet.errors import FleetError
from fleet.params import SimParams
from fleet.sim.faults import FLEET_KINDS, FaultSpec
from fleet.sim.vehicle_core import SimVehicleSpec, VehicleCore
from fleet.stream.time_source import TimeSource

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class InProcessCapture:
    """One photo the simulated camera took: simulator time, estimated pose, gimbal pitch."""

    t_s: float
    pos_ned: np.ndarray  # (3,) metres, the vehicle's local NED (its estimate)
    yaw_rad: float
    gimbal_pitch_rad: float


class InProcessVehicle(VehicleCore):
    """One simulated vehicle without a socket (see the module docstring)."""

    def __init__(self, spec: SimVehicleSpec, seed: int, params: SimParams) -> None:
        super().__init__(spec, seed, params)
        self.home_lla = np.array([spec.home.lat, spec.home.lon, spec.home.alt])
        self.link_up = True
        self.has_camera = spec.has_camera
        self.gimbal_pitch_rad = 0.0
        self.captures: list[InProcessCapture] = []

    # ------------------------------------------------------------------ the link's part
    def link_is_up(self) -> bool:
        return self.link_up

    def set_link_up(self, up: bool) -> None:
        self.link_up = up

    def camera_state(self) -> tuple[float, int]:
        return self.gimbal_pitch_rad, len(self.captures)

    @property
    def talking(self) -> bool:
        """True when its MAVLink module is up and the link is not dropped."""
        return self.link_up and self.ap.t >= self.ap.timing.link_silent_s

    def on_stepped(self) -> None:
        if self.ap.home_changed:
            self.ap.home_changed = False
            self.home_lla = self.geo.lla_uncached(self.ap.home_ned)

    def say(self, severity: int, text: str) -> None:
        self._queue_text(severity, text)


class Serviced(Protocol):
    """What the fleet serves after every physics step (a link, fleet.sim.inprocess)."""

    def service(self, now_s: float) -> None: ...


class InProcessFleet:
    """Simulated vehicles in the ground process, stepped from ``time_source``.

    ``specs``, ``seed``, ``params`` and ``faults`` as for ``fleet.sim.fleet.SimFleet``; noise
    seeded per vehicle from ``SeedSequence([seed, system_id])`` (the same trajectories as
    ``SimFleet`` for the same inputs per step). ``links`` (fleet.sim.inprocess.links_for) makes
    the ground side. Use ``async with fleet.running():`` around the mission (it runs ``run()``
    in a task of its own TaskGroup, cancelled on exit).
    """

    def __init__(self, specs: Sequence[SimVehicleSpec], time_source: TimeSource, seed: int = 0,
                 params: SimParams | None = None, faults: Iterable[FaultSpec] = ()) -> None:
        if not specs:
            raise FleetError("a simulated fleet needs at least one vehicle")
        if len({s.id for s in specs}) != len(specs) or \
                len({s.system_id for s in specs}) != len(specs):
            raise FleetError("duplicate vehicle or system ids in the simulated fleet")
        self.params = params or SimParams()
        self.time_source = time_source
        self.vehicles = [InProcessVehicle(
            s, int(np.random.SeedSequence([seed, s.system_id]).generate_state(1)[0]),
            self.params) for s in specs]
        self._faults = sorted(faults, key=lambda f: f.at_s)
        known = {s.id for s in specs} | {str(s.system_id) for s in specs}
        for f in self._faults:
            if f.vehicle not in known:
                raise FleetError(f"fault {f.kind} names unknown vehicle {f.vehicle!r}")
            if f.kind in FLEET_KINDS:
                raise FleetError(f"fault {f.kind} needs a second MAVLink sender: the UDP "
                                 "fleet (fleet.sim.fleet.SimFleet) has it, not the in-process one")
        self.served: list[Serviced] = []
        self.steps = 0
        self.started = False
        self.on_step: list[Callable[[], None]] = []  # after every step (tests: observers)

    def vehicle(self, key: int | str) -> InProcessVehicle:
        """A vehicle by system id (int) or vehicle id (``"uav2"``)."""
        for v in self.vehicles:
            if v.system_id == key or v.id == key:
                return v
        raise FleetError(f"no simulated vehicle {key!r}")

    async def run(self) -> None:
        """Step the physics forever at ``physics_rate_hz`` on the time source."""
        dt = 1.0 / self.params.physics_rate_hz
        src = self.time_source
        t0 = src.now()
        pending = {v.id: [f for f in self._faults if f.matches(v.id, v.system_id)]
                   for v in self.vehicles}
        self.started = True
        while True:
            await src.sleep_until(t0 + (self.steps + 1) * dt)
            behind = math.floor((src.now() - t0) / dt + 1e-9) - self.steps
            for _ in range(max(1, behind)):  # more than one: catching up after a stall
                for v in self.vehicles:
                    v.step(dt)
                    due = pending[v.id]
                    while due and v.t >= due[0].at_s:
                        f = due.pop(0)
                        log.warning("%s: fault %s %s at t=%.1f s", v.id, f.kind, f.arg, v.t)
                        f.apply(v)
                self.steps += 1
                # served every step, also while catching up: a stalled event loop does not
                # stop MAVSDK's own thread (its setpoint re-send, its telemetry)
                step_s = t0 + self.steps * dt
                for s in list(self.served):
                    s.service(step_s)
                for fn in list(self.on_step):
                    fn()

    @contextlib.asynccontextmanager
    async def running(self) -> AsyncIterator[InProcessFleet]:
        """The fleet stepping in a task while the body runs (structured: one TaskGroup)."""
        try:
            async with asyncio.TaskGroup() as tg:
                task = tg.create_task(self.run(), name="inprocess-fleet")
                try:
                    yield self
                finally:
                    task.cancel()
        except BaseExceptionGroup as group:  # the body's (or the stepping's) one error as is
            if len(group.exceptions) == 1:
                raise group.exceptions[0] from group
            raise
