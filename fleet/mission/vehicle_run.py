"""One vehicle's run state in a fleet mission: what the setpoint loop streams to it, whether it is
under mission control, its setpoint generators and planned paths, its tracking statistics.

``FleetMission.runs[vehicle_id]`` is a ``VehicleRun``. The vehicle's telemetry is on the
``fleet.link.vehicle.Vehicle``; this holds only what the mission decided about it.

The mapping views (``FieldView``, ``FlagView``) show one field of every vehicle's run as a dict
or a set keyed by vehicle id: ``FleetMission.stream``, ``hover_enu``, ``ctl_ok``,
``generators``, ``offboard_ok``, ``held_by_us``, ... (the names of the parallel dicts these
objects replaced, kept for callers written against them). Writing through a view writes the run.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable, Iterator, MutableMapping, MutableSet
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Generic, TypeVar

from fleet.errors import FleetError
from fleet.mission.types import _TrackingStats
from fleet.stream.clock import Clock
from fleet.stream.send_gate import SendGate
from fleet.stream.setpoints import SetpointGenerator, Trajectory
from planner.arrays import FloatArray

V = TypeVar("V")


class StreamMode(StrEnum):
    """What the setpoint loop sends a vehicle (``VehicleRun.stream``; None: nothing)."""

    HOVER = "hover"  # hold at ``hover_enu``
    PLAN = "plan"  # the planned trajectory at mission time
    RETURN = "return"  # the planned return legs at return-clock time
    REJOIN = "rejoin"  # the leg back onto the plan after a failsafe (fleet.mission.rejoin)
    # one vehicle's own planned return at its own clock (fleet.mission.battery_return)
    HOME = "home"


#: the fields whose change bumps the run's ``gate`` (under its lock): what the setpoint thread's
#: prepared round depends on besides the generator's own inputs and the clock
_GATED_FIELDS = frozenset({"stream", "generator"})


@dataclass(eq=False)
class _VehicleRun:
    """The run state of one vehicle of a mission (see the module docstring).

    ``gate`` (fleet.stream.send_gate: the mission's one ``SendGate``, shared by its runs): setting
    ``stream`` or ``generator`` takes its lock, sets the field and bumps its epoch (a new plan
    generator gets the gate too, so its own input changes bump it). ``send_lock`` is the gate's
    lock."""

    vehicle_id: str
    # the mission's gate (a run made alone gets one of its own)
    gate: SendGate = field(default_factory=SendGate, repr=False, compare=False)
    stream: StreamMode | str | None = None
    hover_enu: FloatArray | None = None  # (3,) plan ENU, m: where HOVER holds it
    # not taken by an RC pilot or an autopilot failsafe (False: never forced back)
    controllable: bool = True
    offboard_ok: bool = False  # confirmed OFFBOARD by us, still streaming
    held_by_us: bool = False  # we commanded its Hold: a resume re-enters OFFBOARD
    # left offboard by an autopilot failsafe (not a pilot) in this mode: a resume may rejoin it
    failsafe_mode: str | None = None
    # when it left offboard in the air with no operator action since (mission time source, s):
    # fleet.mission.takeover lands it ``takeover_land_after_s`` later
    left_offboard_s: float | None = None
    generator: SetpointGenerator | None = None  # the plan's setpoints (set on connect)
    return_path: Trajectory | None = None
    return_gen: SetpointGenerator | None = None
    rejoin_path: Trajectory | None = None
    rejoin_gen: SetpointGenerator | None = None
    # its own return while the others fly on (fleet.mission.battery_return): path, setpoints,
    # and the clock they are timed by
    home_path: Trajectory | None = None
    home_gen: SetpointGenerator | None = None
    home_clock: Clock | None = None
    # the keep-out columns (planner.search.kernels.Keepout) the others are re-planned around
    home_keepouts: list[Any] = field(default_factory=list)
    tracking: _TrackingStats = field(default_factory=_TrackingStats)

    def __setattr__(self, name: str, value: Any) -> None:
        gate: SendGate | None = self.__dict__.get("gate")
        if name not in _GATED_FIELDS or gate is None:
            object.__setattr__(self, name, value)
            return
        with gate.lock:
            if name == "generator" and value is not None:
                value.gate = gate
            object.__setattr__(self, name, value)
            gate.bump()

    @property
    def send_lock(self) -> threading.RLock:
        """Held by the setpoint thread while it computes and sends this vehicle's setpoint
        (fleet.mission.fleet_mission, fleet.mission.setpoint_round), and by ``stop_stream``:
        once that returns, nothing more is sent to the vehicle, not even a setpoint computed
        just before. The gate's lock: one for all the runs of a mission."""
        return self.gate.lock

    @property
    def gen(self) -> SetpointGenerator:
        """The plan's setpoint generator; ``FleetError`` before the vehicle connected."""
        if self.generator is None:
            raise FleetError("no setpoint generator (not connected)", self.vehicle_id)
        return self.generator

    def stop_stream(self) -> None:
        """No more setpoints (before Hold / Land, or when it left offboard); waits for a
        setpoint being sent to the vehicle right now."""
        with self.send_lock:
            self.stream = None
            self.offboard_ok = False


class _FieldView(MutableMapping[str, V], Generic[V]):
    """``{vehicle_id: getattr(run, name)}`` over ``runs``, writable. With ``none_is_absent`` a
    vehicle whose field is None is not in the mapping (and deleting sets it to None)."""

    def __init__(self, runs: dict[str, _VehicleRun], name: str,
                 none_is_absent: bool = False) -> None:
        self._runs = runs
        self._name = name
        self._sparse = none_is_absent

    def __getitem__(self, vid: str) -> V:
        val: Any = getattr(self._runs[vid], self._name)
        if self._sparse and val is None:
            raise KeyError(vid)
        return val

    def __setitem__(self, vid: str, value: V) -> None:
        setattr(self._runs[vid], self._name, value)

    def __delitem__(self, vid: str) -> None:
        if not self._sparse or getattr(self._runs[vid], self._name) is None:
            raise KeyError(vid)
        setattr(self._runs[vid], self._name, None)

    def __iter__(self) -> Iterator[str]:
        return (vid for vid, r in self._runs.items()
                if not self._sparse or getattr(r, self._name) is not None)

    def __len__(self) -> int:
        return sum(1 for _ in self)

    def __repr__(self) -> str:
        return f"FieldView({self._name}: {dict(self.items())!r})"


class _FlagView(MutableSet[str]):
    """``{vehicle_id for runs whose boolean field name is True}``, writable."""

    def __init__(self, runs: dict[str, _VehicleRun], name: str) -> None:
        self._runs = runs
        self._name = name

    def __contains__(self, vid: object) -> bool:
        r = self._runs.get(vid) if isinstance(vid, str) else None
        return bool(r is not None and getattr(r, self._name))

    def __iter__(self) -> Iterator[str]:
        return (vid for vid, r in self._runs.items() if getattr(r, self._name))

    def __len__(self) -> int:
        return sum(1 for _ in self)

    def add(self, vid: str) -> None:
        setattr(self._runs[vid], self._name, True)

    def discard(self, vid: str) -> None:
        if vid in self._runs:
            setattr(self._runs[vid], self._name, False)

    def update(self, vids: Iterable[str]) -> None:
        for vid in vids:
            self.add(vid)

    def difference_update(self, vids: Iterable[str]) -> None:
        for vid in vids:
            self.discard(vid)

    def __repr__(self) -> str:
        return f"FlagView({self._name}: {sorted(self)!r})"


def _view(name: str, sparse: bool = False) -> Any:
    """A property: ``FieldView`` of the runs' field ``name`` (fleet.mission.vehicle_run)."""
    return property(lambda self: _FieldView(self.runs, name, none_is_absent=sparse),
                    doc=f"{{vehicle_id: VehicleRun.{name}}} (a writable view of ``runs``)")


def _flags(name: str) -> Any:
    """A property: ``FlagView`` of the runs' boolean field ``name`` (fleet.mission.vehicle_run)."""
    return property(lambda self: _FlagView(self.runs, name),
                    doc=f"{{vehicle_id whose VehicleRun.{name}}} (a writable view of ``runs``)")
