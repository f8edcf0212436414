"""Connecting a fleet mission's vehicles: every vehicle in parallel, its health, its GPS origin
(the plan-to-vehicle frame), its setpoint generator and its camera."""

from __future__ import annotations

import asyncio
import logging

from fleet.errors import ConnectionFailed, FleetError
from fleet.mission.core import MissionCore
from fleet.mission.state import FleetPhase
from fleet.safety.single_autopilot import start_watches
from fleet.stream.setpoints import SetpointGenerator


async def _connect_fleet(m: MissionCore) -> None:
    """Connect every vehicle (in parallel); ``ConnectionFailed`` names the ones missing."""
    m.bind_loop()
    m.set_phase(FleetPhase.CONNECTING)
    vs = list(m.vehicles.values())
    res = await asyncio.gather(*(v.connect() for v in vs), return_exceptions=True)
    errs = [(v, r) for v, r in zip(vs, res, strict=True) if isinstance(r, BaseException)]
    if errs:
        m.set_phase(FleetPhase.FAILED)
        for v, r in errs:
            m.emit("connection_failed", str(r), v.id, logging.ERROR)
        first = errs[0][1]
        if len(errs) == 1 and isinstance(first, FleetError):
            raise first
        names = ", ".join(v.id for v, _ in errs)
        raise ConnectionFailed(f"vehicles {names} did not connect: "
                               + "; ".join(str(r) for _, r in errs))
    for v in vs:
        v.add_listener(m.on_telemetry_change)
    start_watches(m.vehicles, m.tol)  # the single-autopilot guard's recording (the preflight)
    try:
        await asyncio.gather(*(v.wait_healthy() for v in vs))
        await asyncio.gather(*(v.read_origin(m.plan.origin) for v in vs))
    except FleetError as err:
        m.set_phase(FleetPhase.FAILED)
        m.emit("connection_failed", str(err), err.vehicle_id, logging.ERROR)
        raise
    for v in vs:
        assert v.frame is not None
        m.runs[v.id].generator = SetpointGenerator(v.id, m.vplans[v.id].trajectory, v.frame)
        m.cameras[v.id] = v.make_camera()
    await asyncio.gather(*(c.setup() for c in m.cameras.values()))
    for vid, cam in m.cameras.items():
        if cam.virtual and m.captures.per_vehicle[vid].captures:
            m.emit("virtual_camera", f"no camera ({cam.reason}): captures will be "
                   "recorded as virtual", vid, logging.WARNING)
    m.emit("connected", f"connected {len(vs)} vehicles", origins={
        v.id: v.origin.model_dump() if v.origin else None for v in vs})
