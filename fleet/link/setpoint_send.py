"""The offboard setpoint send of a MAVSDK vehicle: through the binding, packed, or bound.

``SetpointSender`` is the part of ``fleet.link.vehicle.Vehicle`` the setpoint thread calls, at
``FlightTolerances.setpoint_rate_hz`` per vehicle, under the mission's send lock
(fleet.stream.send_gate). The vehicle holds one (``Vehicle.setpoints``), attaches MAVSDK's
``offboard`` plugin to it on connect and detaches it on close; its send calls are the sender's
own bound methods (``Vehicle.send_setpoint`` is ``Vehicle.setpoints.send_setpoint``), so the
vehicle adds no call level on the setpoint thread's path:

- ``send_setpoint``: position + velocity + acceleration feed-forward + yaw through MAVSDK's
  Python binding (the call only queues a MAVLink message; MAVSDK re-sends the last one);
- ``pack_setpoint`` / ``send_packed``: the same setpoint packed into the binding's C structs
  before the thread sleeps, sent with the GIL kept through the C call when
  ``tol.setpoint_send_gil_held`` (fleet.link.offboard_direct says why that cannot deadlock);
- ``bind_packed``: ``send_packed`` as one call with its lookups done before the sleep
  (fleet.mission.setpoint_round's prepared round).

Every send counts in ``sent`` (``Vehicle.start_offboard`` refuses without any). It takes no lock
of its own: the send lock is the caller's.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

from mavsdk.plugins.offboard import AccelerationNed, Offboard, PositionNedYaw, VelocityNedYaw

from fleet.errors import ConnectionFailed
from fleet.link.offboard_direct import DirectOffboard, PackedSetpoint, pack
from fleet.params import FlightTolerances
from fleet.stream.setpoints import Setpoint


class SetpointSender:
    """The setpoint send of vehicle ``vehicle_id``. Owns the MAVSDK ``offboard`` plugin the
    setpoints go through (``offboard``: None before ``attach`` and after ``detach``), the count
    of setpoints sent (``sent``) and the GIL-held view of the plugin (``DirectOffboard``, made
    at the first packed send and remade when the plugin changes)."""

    def __init__(self, vehicle_id: str, tol: FlightTolerances) -> None:
        self.id = vehicle_id
        self.tol = tol
        self.offboard: Offboard | None = None  # written by attach / detach only
        self.sent = 0
        self._direct: DirectOffboard | None = None  # send_packed's view of ``offboard``

    def attach(self, offboard: Offboard) -> None:
        """Send through ``offboard`` from now on (the vehicle connected)."""
        self.offboard = offboard
        self._direct = None

    def detach(self) -> Offboard | None:
        """Send nothing any more (``ConnectionFailed``; a bound send refuses too): the plugin
        that was attached, for its owner to release."""
        off, self.offboard, self._direct = self.offboard, None, None
        return off

    def _need_offboard(self) -> Offboard:
        if self.offboard is None:
            raise ConnectionFailed("not connected", self.id)
        return self.offboard

    def send_setpoint(self, sp: Setpoint) -> None:
        """Position + velocity + acceleration feed-forward + yaw (degrees), vehicle NED."""
        off = self._need_offboard()
        p, v, a = sp.pos_ned, sp.vel_ned, sp.acc_ned
        yaw = sp.yaw_deg
        off.set_position_velocity_acceleration_ned(
            PositionNedYaw(float(p[0]), float(p[1]), float(p[2]), yaw),
            VelocityNedYaw(float(v[0]), float(v[1]), float(v[2]), yaw),
            AccelerationNed(float(a[0]), float(a[1]), float(a[2])))
        self.sent += 1

    def pack_setpoint(self, sp: Setpoint) -> PackedSetpoint:
        """``sp`` in the C structs of MAVSDK's setpoint call (fleet.link.offboard_direct)."""
        return pack(sp)

    def send_packed(self, packed: PackedSetpoint) -> None:
        """``packed`` sent as ``send_setpoint`` sends it, with the GIL kept through the call when
        ``tol.setpoint_send_gil_held`` (fleet.link.offboard_direct), else through the binding."""
        if not self.tol.setpoint_send_gil_held:
            self.send_setpoint(packed.setpoint)
            return
        self._direct_for(self._need_offboard()).send(packed)
        self.sent += 1

    def _direct_for(self, off: Offboard) -> DirectOffboard:
        direct = self._direct
        if direct is None or direct.plugin is not off:
            direct = self._direct = DirectOffboard(off)
        return direct

    def bind_packed(self, packed: PackedSetpoint) -> Callable[[], None]:
        """``send_packed(packed)`` as one call with the lookups done now (the setpoint thread's
        prepared round binds it before its sleep: fleet.mission.setpoint_round). At the call:
        if the offboard plugin is still the one bound, its handle, the C call and the count;
        otherwise ``send_packed`` as it is then."""
        if not self.tol.setpoint_send_gil_held:
            return partial(self.send_setpoint, packed.setpoint)
        off = self._need_offboard()
        c_send = self._direct_for(off).bind(packed)

        def send() -> None:
            if self.offboard is not off:
                self.send_packed(packed)
                return
            c_send()
            self.sent += 1

        return send
