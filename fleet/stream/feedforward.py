"""The autopilot's control model that the setpoints' feed-forward compensates
(fleet.stream.setpoints).

PX4's multicopter position controller maps the acceleration setpoint to thrust with no drag model
and subtracts ``MPC_XY_VEL_D_ACC * dv/dt`` in its velocity loop. Read from the autopilot where it
has the parameters: ``SIH_KDV / SIH_MASS`` (PX4 SIH's linear drag per unit mass, 1/s) and
``MPC_XY_VEL_D_ACC``; an autopilot without them gets no correction. PX4 does not answer an
unknown parameter name, so a read of an absent one takes MAVSDK's parameter timeout (~3 s): the
reads run while the vehicles climb.
"""

from __future__ import annotations

import asyncio
import math

from fleet.errors import FleetError
from fleet.link.protocol import VehicleLink
from fleet.mission.core import MissionCore


async def sih_drag_per_s(v: VehicleLink) -> float | None:
    """``SIH_KDV / SIH_MASS`` (1/s), or None when the autopilot has no such parameters."""
    try:
        kdv = await v.get_param("SIH_KDV", "float")
        mass = await v.get_param("SIH_MASS", "float")
    except FleetError:
        return None
    if not (math.isfinite(kdv) and math.isfinite(mass)) or mass <= 0 or kdv < 0:
        return None
    return kdv / mass


async def velocity_d_gain(v: VehicleLink) -> float | None:
    """PX4's horizontal velocity-loop D gain ``MPC_XY_VEL_D_ACC`` (None if absent)."""
    try:
        d = await v.get_param("MPC_XY_VEL_D_ACC", "float")
    except FleetError:
        return None
    return d if math.isfinite(d) and 0.0 <= d < 2.0 else None


async def read_feed_forward(m: MissionCore) -> None:
    """Set every generator's feed-forward model: linear drag (the configured
    ``drag_ff_per_s``, else the autopilot's SIH model, else 0), the horizontal acceleration gain
    ``1 + MPC_XY_VEL_D_ACC`` (1 when absent) and the configured ``setpoint_lead_s``."""
    vids = [vid for vid, r in m.runs.items() if r.generator is not None]

    async def one(vid: str) -> tuple[float, float]:
        v = m.vehicles[vid]
        if m.tol.drag_ff_per_s is not None:
            drag: float | None = m.tol.drag_ff_per_s
            d = await velocity_d_gain(v)
        else:
            drag, d = await asyncio.gather(sih_drag_per_s(v), velocity_d_gain(v))
        return drag or 0.0, 1.0 + (d or 0.0)

    got = await asyncio.gather(*(one(vid) for vid in vids))
    for vid, (drag, gain) in zip(vids, got, strict=True):
        gen = m.runs[vid].gen
        gen.drag_per_s = drag
        gen.acc_xy_gain = gain
        gen.lead_s = m.tol.setpoint_lead_s
    if any(d or g != 1.0 for d, g in got):
        m.emit("feed_forward", "acceleration feed-forward: " + ", ".join(
            f"{vid} drag {d:.2f}/s, xy gain {g:.2f}" for vid, (d, g) in zip(vids, got,
                                                                          strict=True)),
            drag_per_s={vid: d for vid, (d, _) in zip(vids, got, strict=True)},
            acc_xy_gain={vid: g for vid, (_, g) in zip(vids, got, strict=True)},
            lead_s=m.tol.setpoint_lead_s)
