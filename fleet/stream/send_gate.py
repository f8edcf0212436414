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
