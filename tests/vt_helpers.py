"""Virtual-time flights: a ``FleetMission`` on an in-process simulated fleet
(fleet.sim.inprocess), everything on one ``VirtualTime`` (fleet.stream.virtual_time).

``VtFlight(plan).fly(scenario)`` connects, runs the preflight, starts ``run()`` and awaits
``scenario(flight, task)`` while it flies, then the end of ``run()``. The scenario waits on
mission events (``event``) and on conditions checked after every physics step (``until``), both
futures: nothing polls, and a wait ends early (with the recent events) when ``run()`` ends.
Virtual time does not move while the loop works, so these flights are the same on a busy machine
as on an idle one: ``cpu_s`` (process CPU time of the flight) is reported, never asserted.
"""

from __future__ import annotations

import asyncio
import sys
import time
from collections.abc import Awaitable, Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

from fleet.link import FleetConfig
from fleet.mission import FleetMission, FlightEvent, FlightResult, MissionRecorder
from fleet.params import FlightTolerances, SimParams
from fleet.sim import (
    FaultSpec,
    InProcessFleet,
    InProcessVehicle,
    SimVehicleSpec,
    links_for,
    sim_specs_for,
)
from fleet.stream import VirtualTime, run_virtual
from planner.frames import geodetic_to_enu
from planner.io import Plan
from planner.params import SafetyParams

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import FAST_SIM, fleet_for, launch_points, safety, tolerances

Scenario = Callable[["VtFlight", "asyncio.Task[FlightResult]"], Awaitable[None]]
#: the simulator of the virtual-time flights: the fast timing profile, physics at 50 Hz (the
#: least SimParams allows; the UDP flights step at 100 Hz): half the CPU of a flight, the
#: scenarios' subject being the mission's logic (the physics' fidelity: tests/test_sim_*.py)
VT_SIM = FAST_SIM.model_copy(update={"physics_rate_hz": 50.0})
#: virtual seconds a scenario's wait may take by default (a bound on the simulated flight,
#: not on the machine: virtual time does not pass while the loop works)
WAIT_S = 120.0


async def settle(fut: asyncio.Future[Any], what: str, timeout_s: float,
                 describe: Callable[[], str], ends: asyncio.Future[Any] | None = None) -> Any:
    """``fut``'s result once it is done; an AssertionError naming ``what``, why it was not
    (``timeout_s`` of virtual time passed, or ``ends``, the flight's task, ended first) and
    ``describe()`` (the last state seen, recent events) otherwise."""
    waits: set[asyncio.Future[Any]] = {fut}
    if ends is not None:
        waits.add(ends)
    done, _ = await asyncio.wait(waits, timeout=timeout_s, return_when=asyncio.FIRST_COMPLETED)
    if fut in done:
        return fut.result()
    fut.cancel()
    why = "the flight ended" if ends is not None and ends.done() else \
        f"not within {timeout_s:.0f} s (virtual)"
    raise AssertionError(f"waiting for {what}: {why}; {describe()}")


async def until_stepped(sim: InProcessFleet, cond: Callable[[], bool], what: str,
                        timeout_s: float, describe: Callable[[], str],
                        ends: asyncio.Future[Any] | None = None) -> None:
    """Until ``cond()`` holds, checked now and after every physics step of ``sim`` (a future:
    nothing polls); fails as ``settle`` does."""
    if cond():
        return
    fut: asyncio.Future[None] = asyncio.get_running_loop().create_future()

    def check() -> None:
        if not fut.done() and cond():
            fut.set_result(None)
    sim.on_step.append(check)
    try:
        await settle(fut, what, timeout_s, describe, ends)
    finally:
        sim.on_step.remove(check)


class VtFlight:
    """One mission flown in virtual time (see the module docstring)."""

    def __init__(self, plan: Plan, tol: FlightTolerances | None = None,
                 safety_params: SafetyParams | None = None,
                 specs: list[SimVehicleSpec] | None = None, fleet: FleetConfig | None = None,
                 faults: Iterable[FaultSpec] = (), sim_params: SimParams = VT_SIM,
                 recorder: MissionRecorder | None = None) -> None:
        self.plan = plan
        self.vt = VirtualTime()
        self.sim = InProcessFleet(specs or sim_specs_for(launch_points(plan), plan.origin),
                                  self.vt, params=sim_params, faults=faults)
        self.m = FleetMission(plan, fleet or fleet_for(len(plan.vehicles), 0),
                              tol or tolerances(), safety_params or safety(), recorder,
                              time_source=self.vt, links=links_for(self.sim))
        self.cpu_s = 0.0
        self.virtual_s = 0.0
        self._task: asyncio.Task[FlightResult] | None = None

    def vehicle(self, vid: str) -> InProcessVehicle:
        return self.sim.vehicle(vid)

    # --- running ---------------------------------------------------------------------------
    def fly(self, scenario: Scenario | None = None, preflight: bool = True) -> FlightResult:
        """The whole flight; ``run()``'s result (its exception propagates)."""
        cpu0, t0 = time.process_time(), self.vt.now()
        try:
            return run_virtual(self._main(scenario, preflight), self.vt)
        finally:
            self.cpu_s = time.process_time() - cpu0
            self.virtual_s = self.vt.now() - t0
            print(f"virtual-time flight: {self.virtual_s:.1f} s simulated in "
                  f"{self.cpu_s:.2f} s CPU")

    def run_async(self, main: Callable[[VtFlight], Awaitable[Any]]) -> Any:
        """``main(self)`` with the fleet stepping (for connect / preflight-only cases)."""
        async def body() -> Any:
            async with self.sim.running():
                try:
                    return await main(self)
                finally:
                    await self.m.close()
        return run_virtual(body(), self.vt)

    async def _main(self, scenario: Scenario | None, preflight: bool) -> FlightResult:
        async with self.sim.running():
            try:
                await self.m.connect()
                if preflight:
                    await self.m.preflight()
                self._task = asyncio.create_task(self.m.run())
                if scenario is not None:
                    try:
                        await scenario(self, self._task)
                    except BaseException:
                        if not self._task.done():
                            self._task.cancel()
                            await asyncio.gather(self._task, return_exceptions=True)
                        raise
                return await self._task
            finally:
                await self.m.close()

    # --- waits (futures, resolved by events or physics steps) -------------------------------
    def describe(self) -> str:
        """The last state seen: phase, mission time, recent events (for a failed wait)."""
        recent = [f"{e.kind}: {e.message}" for e in self.m.events
                  if e.kind not in ("status_text", "flight_mode")][-12:]
        return (f"phase {self.m.phase}, mission time {self.m.mission_time_s:.1f} s; recent "
                "events:\n  " + "\n  ".join(recent))

    async def event(self, kind: str, vehicle: str | None = None,
                    timeout_s: float = WAIT_S) -> FlightEvent:
        """The first event ``kind`` (of ``vehicle``), already emitted or the next one."""
        def match(e: FlightEvent) -> bool:
            return e.kind == kind and (vehicle is None or e.vehicle_id == vehicle)
        for e in self.m.events:
            if match(e):
                return e
        fut: asyncio.Future[FlightEvent] = asyncio.get_running_loop().create_future()

        def on(e: FlightEvent) -> None:
            if match(e) and not fut.done():
                fut.set_result(e)
        self.m.on_event.append(on)
        try:
            ev: FlightEvent = await settle(fut, f"event {kind}", timeout_s, self.describe,
                                           self._task)
            return ev
        finally:
            self.m.on_event.remove(on)

    async def until(self, cond: Callable[[], bool], what: str,
                    timeout_s: float = WAIT_S) -> None:
        """Until ``cond()`` holds, checked now and after every physics step."""
        await until_stepped(self.sim, cond, what, timeout_s, self.describe, self._task)

    async def executing(self, tau_s: float) -> None:
        """Until the fleet executes its plan at mission time ``tau_s`` or later."""
        await self.until(lambda: self.m.phase == "executing" and self.m.mission_time_s >= tau_s,
                         f"executing at mission time {tau_s:.1f} s")

    # --- ground truth ------------------------------------------------------------------------
    def on_ground(self) -> dict[str, bool]:
        """Per vehicle: disarmed and not in the air (the simulator's truth)."""
        return {v.id: not v.true_state().armed and not v.true_state().in_air
                for v in self.sim.vehicles}

    def landed_from_launch_m(self, vid: str) -> float:
        """Horizontal distance (m) of ``vid``'s true position from its plan launch point."""
        at = geodetic_to_enu(self.vehicle(vid).true_state().lla, self.plan.origin)
        vp = next(v for v in self.plan.vehicles if v.id == vid)
        return float(np.linalg.norm(at[:2] - np.asarray(vp.launch_enu)[:2]))

    def kinds(self) -> list[str]:
        return [e.kind for e in self.m.events]
