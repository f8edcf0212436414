"""One lock and one epoch for everything a prepared setpoint depends on.

The setpoint thread computes the plan's setpoints before it sleeps
(fleet.mission.setpoint_round.PreparedRound) and, after the wake-up, may send them only if
nothing they were computed from changed meanwhile. Checking each input of each vehicle after
the wake-up is send lateness (every line after the wake-up is: the thread can be preempted
there). So every writer of such an input bumps one integer, ``SendGate.epoch``, and the round
compares one int under one lock:

- ``Clock`` (its rate schedule: start, pause, resume, freeze, reset), when it has a gate;
- ``SetpointGenerator`` (the trajectory and its fast twin, lead, feed-forward gains, frame:
  ``SetpointGenerator.inputs``), when it has a gate;
- ``VehicleRun`` (its stream mode and its plan generator), always under ``lock``;
- ``DeadMan`` (a trip and a reset), under ``lock`` inside its own lock.

``bump`` stores a value never stored before (``itertools.count``, whose ``next`` is one C call,
atomic under the GIL), so two writers racing cannot bring the epoch back to a value a round
was prepared with: an unchanged epoch means no writer stored anything since it was read. A
writer changes its state first and bumps after; a round reads the epoch before it reads any
state. Writers that must exclude a round being sent (``VehicleRun.stop_stream``: nothing is
sent once it returned; a dead-man trip: nothing is sent once tripped) change their state and
bump while holding ``lock``, which the round holds from its epoch check to its last send.
``lock`` is re-entrant: a writer holding it (``stop_stream``) may set fields that bump under
it again.

Lock order (reviewed after ``VehicleRun.__setattr__`` began taking ``lock`` on every write of
``stream`` and ``generator``): a thread holding one of these locks takes only those below it.

1. ``DeadMan._lock`` (fleet.safety.deadman; not re-entrant). Held by ``stream_round`` (the
   setpoint thread's round) and ``bridge_if_late`` (the dead-man thread's bridge) around their
   sends, and by a trip or a reset around ``_set_tripped``: each takes ``lock`` inside it.
2. ``lock`` (this one; every ``VehicleRun.send_lock``). Held by the rounds' sends
   (fleet.mission.setpoint_round), ``VehicleRun.stop_stream``, ``VehicleRun.__setattr__`` (a
   write of ``stream`` / ``generator``, bump included) and ``DeadMan._set_tripped``.
3. What the link's send takes inside it: the in-process link's vehicle lock
   (fleet.sim.vehicle_core ``lock``, also taken by its commands and ``emergency_hold_blocking``),
   MAVSDK's own mutexes inside the C call (fleet.link.offboard_direct: why keeping the GIL there
   cannot deadlock), the logging handlers' locks of a ``log.debug``.

Why no path inverts it: every writer of ``stream`` / ``generator`` (phases, sequence, rejoin,
watch, stall, battery_return, sorties, dropout, connect, recovery, ``MissionCore.hold_all`` and
``land_vehicle``, hence daemon.service.keep_landing) runs on the event loop and holds neither
the dead-man's lock nor a link's lock when it writes; daemon.service.failure writes neither. No
method that takes the dead-man's lock (``beat``, ``check``, ``arm``, ``reset``,
``stream_round``, ``bridge_if_late``) is called while ``lock`` is held: they run on the loop
outside any send, or are the outermost frame of the setpoint and dead-man threads' rounds. The
round's sends under the dead-man's lock write no gated field (they read ``stream`` only).
``DeadMan.quiet_at`` and ``tripped`` are read without its lock. The Hold after a trip
(``DeadMan._hold_all``, then ``on_trip``) runs with no lock of the list held (``_serve_pending``
lets go of the dead-man's first), and the mission's ``on_trip`` (fleet.mission.stall) only
hands the trip to the loop, where the streams are stopped and the dead-man reset. The sim and
the links never call back into the mission under their locks: telemetry reaches its listeners
on the loop through ``call_soon_threadsafe`` (fleet.link.telemetry), even when the in-process
fleet delivers it under its vehicle lock.
"""

from __future__ import annotations

import itertools
import threading


class SendGate:
    """``lock`` (re-entrant) and ``epoch`` (see the module docstring)."""

    __slots__ = ("_ids", "epoch", "lock")

    def __init__(self) -> None:
        self.lock = threading.RLock()
        self._ids = itertools.count(1)
        self.epoch = 0

    def bump(self) -> None:
        """Something a prepared setpoint depends on changed (call after the change)."""
        self.epoch = next(self._ids)
