"""The offboard setpoint send of a MAVSDK vehicle: through the binding, packed, or bound.

``SetpointSend`` is the part of ``fleet.link.vehicle.Vehicle`` the setpoint thread calls, at
``FlightTolerances.setpoint_rate_hz`` per vehicle, under the mission's send lock
(fleet.stream.send_gate):

- ``send_setpoint``: position + velocity + acceleration feed-forward + yaw through MAVSDK's
  Python binding (the call only queues a MAVLink message; MAVSDK re-sends the last one);
- ``pack_setpoint`` / ``send_packed``: the same setpoint packed into the binding's C structs
  before the thread sleeps, sent with the GIL kept through the C call when
  ``tol.setpoint_send_gil_held`` (fleet.link.offboard_direct says why that cannot deadlock);
- ``bind_packed``: ``send_packed`` as one call with its lookups done before the sleep
  (fleet.mission.setpoint_round's prepared round).

Every send counts in ``setpoints_sent`` (``Vehicle.start_offboard`` refuses without any). It
takes no lock of its own: the send lock is the caller's.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

from mavsdk.plugins.offboard import AccelerationNed, Offboard, PositionNedYaw, VelocityNedYaw

from fleet.errors import ConnectionFailed
from fleet.link.offboard_direct import DirectOffboard, PackedSetpoint, pack
from fleet.params import FlightTolerances
from fleet.stream.setpoints import Setpoint


class SetpointSend:
    """The setpoint send of a vehicle with a MAVSDK ``offboard`` plugin (a mixin of
    ``fleet.link.vehicle.Vehicle``, which sets the attributes below)."""

    id: str
    tol: FlightTolerances
    offboard: Offboard | None  # None before connect() and after close()
    setpoints_sent: int
    _direct_offboard: DirectOffboard | None  # send_packed's view of ``offboard``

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
        self.setpoints_sent += 1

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
        self.setpoints_sent += 1

    def _direct_for(self, off: Offboard) -> DirectOffboard:
        direct = self._direct_offboard
        if direct is None or direct.plugin is not off:
            direct = self._direct_offboard = DirectOffboard(off)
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
            self.setpoints_sent += 1

        return send
