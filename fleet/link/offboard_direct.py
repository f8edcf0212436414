"""Offboard setpoints handed to MAVSDK without giving up the GIL.

The mavsdk 4.x binding calls ``mavsdk_offboard_set_position_velocity_acceleration_ned`` through
a ``ctypes.CDLL``, which releases the GIL around every foreign call. Each call is short (it
stores the setpoint and sends one UDP datagram from the calling thread, ~10-30 us), but every
release hands the GIL to whichever thread waits for it (the event loop, a MAVSDK callback), and
taking it back can wait for that thread, preempted by the OS on a loaded machine: once per
vehicle per round. ``DirectOffboard`` calls the same C function of the same loaded library
through a ``ctypes.PyDLL`` view, which keeps the GIL held, with its argument structs built before
the thread sleeps (``pack``), so the round's sends need the GIL once.

Why holding the GIL through the call cannot deadlock (read from the binding and MAVSDK's
design, checked by the flights in tests/test_fly_*.py and bench/bench_fleet.py --px4): the
call takes MAVSDK's offboard mutex and the connection's send path. Threads holding those
never wait for the GIL meanwhile: MAVSDK's resend timer and receive thread run C++ only, our
other calls into MAVSDK (commands, the dead-man's Hold) go through the ``CDLL`` and release the
GIL before they take any MAVSDK lock, and MAVSDK runs user callbacks (the only C++ -> Python
calls, which take the GIL) from its callback thread after it let go of its queue lock. The
setter never waits for a callback.

``pack`` copies the setpoint into the binding's own C structs (``PositionNedYawCStruct`` etc.:
the same types and the same ``argtypes`` as the binding's call); ``send`` checks the result
code as the binding does (``OffboardError`` on anything but SUCCESS). The plugin's handle is
read at each ``send`` (``_require_handle``: an error once the plugin was destroyed), never
cached. ``bind(packed)`` is ``send`` with the lookups done before the sleep: one closure that,
at the call, reads the handle, makes the C call and checks its result (the setpoint thread's
prepared round calls it right after the wake-up, when every Python frame is send lateness).
"""

from __future__ import annotations

import ctypes
import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from mavsdk.plugins.offboard.offboard import (
    AccelerationNedCStruct,
    Offboard,
    OffboardError,
    OffboardResult,
    PositionNedYawCStruct,
    VelocityNedYawCStruct,
)

from fleet.stream.setpoints import Setpoint

log = logging.getLogger(__name__)
_FN = "mavsdk_offboard_set_position_velocity_acceleration_ned"
_SUCCESS = int(OffboardResult.SUCCESS)


@dataclass(frozen=True)
class PackedSetpoint:
    """A setpoint as the C call takes it (vehicle NED, yaw in degrees); ``setpoint`` the source."""

    setpoint: Setpoint
    pos: PositionNedYawCStruct
    vel: VelocityNedYawCStruct
    acc: AccelerationNedCStruct


def pack(sp: Setpoint) -> PackedSetpoint:
    """``sp`` in the C structs of the binding's call (float32, as the binding converts it)."""
    p, v, a = sp.pos_ned, sp.vel_ned, sp.acc_ned
    yaw = sp.yaw_deg
    return PackedSetpoint(sp, PositionNedYawCStruct(float(p[0]), float(p[1]), float(p[2]), yaw),
                          VelocityNedYawCStruct(float(v[0]), float(v[1]), float(v[2]), yaw),
                          AccelerationNedCStruct(float(a[0]), float(a[1]), float(a[2])))


class DirectOffboard:
    """``send(packed)``: the binding's setpoint call on ``plugin`` with the GIL kept."""

    def __init__(self, plugin: Offboard) -> None:
        lib: Any = plugin._lib
        cdll_fn = getattr(lib, _FN)
        fn = getattr(ctypes.PyDLL(lib._name, handle=lib._handle), _FN)
        fn.argtypes, fn.restype = cdll_fn.argtypes, cdll_fn.restype
        self.plugin = plugin
        self._fn = fn

    def send(self, packed: PackedSetpoint) -> None:
        rc = self._fn(self.plugin._require_handle(), packed.pos, packed.vel, packed.acc)
        if rc != _SUCCESS:
            raise OffboardError(OffboardResult(rc), "set_position_velocity_acceleration_ned()")

    def bind(self, packed: PackedSetpoint) -> Callable[[], None]:
        """``send(packed)`` as one call, everything but the handle looked up now."""
        fn, handle_of = self._fn, self.plugin._require_handle
        pos, vel, acc = packed.pos, packed.vel, packed.acc

        def send() -> None:
            rc = fn(handle_of(), pos, vel, acc)
            if rc != _SUCCESS:
                raise OffboardError(OffboardResult(rc), "set_position_velocity_acceleration_ned()")

        return send
