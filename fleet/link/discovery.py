"""Finding a vehicle's autopilot among the systems its MAVSDK instance discovers.

``discover_autopilot`` is ``fleet.link.vehicle.Vehicle.connect``'s wait for the autopilot: each
vehicle has its own ``Mavsdk`` holding its one connection, so the system that answers on the
vehicle's URL is known to be that vehicle, a wrong system id is reported with the URL it came
from, and a vehicle that never answers is named (``ConnectionFailed``) after the timeout.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Callable

from mavsdk.asyncio import Mavsdk, System

from fleet.errors import ConnectionFailed
from fleet.link.config import VehicleConfig

log = logging.getLogger(__name__)


async def _autopilot(mav: Mavsdk, config: VehicleConfig) -> System | None:
    """The system with an autopilot among those ``mav`` discovered (None: none yet);
    ``ConnectionFailed`` when it has another system id than ``config``'s."""
    for s in await mav.get_systems():
        if not await s.has_autopilot():
            continue
        sysid = await s.get_system_id()
        if sysid != config.system_id:
            raise ConnectionFailed(f"{config.url} answered with system id {sysid}, "
                                   f"expected {config.system_id}", config.id)
        return s
    return None


async def discover_autopilot(mav: Mavsdk, config: VehicleConfig, now_s: Callable[[], float],
                             timeout_s: float, recheck_s: float) -> System:
    """Until ``mav`` discovers ``config``'s autopilot (``now_s``: the link's clock): woken by
    MAVSDK's new-system notification (``on_new_system``), looked at again every ``recheck_s``
    (``FlightTolerances.wait_recheck_s``) for a system whose autopilot component shows only
    after the system was discovered; ``ConnectionFailed`` past ``timeout_s``."""
    new_system = asyncio.Event()

    async def notifications() -> None:
        async for _ in mav.on_new_system():
            new_system.set()

    task = asyncio.get_running_loop().create_task(notifications(), name=f"{config.id}-discover")
    try:
        await asyncio.sleep(0)  # subscribed before the first look: nothing is missed
        deadline = now_s() + timeout_s
        while True:
            new_system.clear()  # before the look: a discovery during it wakes the wait
            s = await _autopilot(mav, config)
            if s is not None:
                return s
            left = deadline - now_s()
            if left <= 0:
                raise ConnectionFailed(
                    f"no autopilot answered on {config.url} (system id "
                    f"{config.system_id}) within {timeout_s:.0f} s", config.id)
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(new_system.wait(), min(left, recheck_s))
    finally:
        task.cancel()
        await asyncio.wait([task])  # a cancellation of this call itself still propagates
        if not task.cancelled() and task.exception() is not None:  # only wakes were lost
            log.debug("%s: new-system notifications ended: %s", config.id, task.exception())
