"""The daemon's mission state machine, table-driven.

States (shown in every status)::

    IDLE -> PLANNING -> PLANNED -> PREFLIGHT -> TAKEOFF -> EXECUTING <-> PAUSED -> RETURNING
         -> LANDED,  and ABORTED / FAILED
    IDLE -> RECOVERING -> RETURNING -> LANDED / ABORTED / FAILED   (after a ground-station crash)

SWAP (a plan with sorties, fleet.mission.sorties): a sortie has landed, every vehicle is disarmed
on the ground and the fleet waits for the operator to swap batteries and SD cards; ``resume`` (or
``next_sortie``, which needs no ``pause_id``) flies the next sortie (PREFLIGHT, TAKEOFF, ...;
a failed preflight comes back to SWAP), ``land`` or ``abort`` end the mission there (RETURNING
until the fleet confirms: no vehicle is in the air).

RETURNING covers both the return legs and landing (the per-vehicle states and the fleet phase say
which). ABORTED is where an aborted mission ends once the fleet is down (abort = hold, then return
and land; while that happens the state is RETURNING with ``aborting`` set). ``abort`` while
PLANNING cancels the planning run and goes back to IDLE. FAILED: planning,
connection, preflight or flight failed; ``reason`` says why.

RECOVERING: a daemon that starts and finds an unfinished mission (no summary, last state one in
which vehicles fly) reconnects to that mission's vehicles (its config snapshot and plan are in the
mission directory) without preflight or arming, and reports each vehicle's state. The vehicles
hold on their own meanwhile (PX4 offboard-loss failsafe); nothing is streamed to them. Accepted:
``return`` (planned separated return legs for the vehicles in the air, then land), ``land`` (land
where they are) and ``abort`` (as return, ends ABORTED); vehicles on the ground stay there, a
vehicle an RC pilot flies is left to the pilot. ``plan`` and ``start`` are refused until the
recovered mission has ended. The recovered run records into the same mission directory, appended,
every record tagged with its ``run`` number (daemon.service.recovery). A mission that stopped in
SWAP is continued there instead (RECOVERING while its vehicles connect, then SWAP; mission clock
and capture manifest carried on: daemon.service.swap_recovery).

Two kinds of input drive it:

- operator commands (``plan``, ``start``, ``pause``, ``resume``, ``abort``, ``return``, ``land``):
  looked up in ``COMMAND_TABLE``; a command that does not fit the current state raises
  ``CommandRejected`` with the reason, and nothing changes;
- internal events (``planned``, ``plan_failed``, fleet phase changes, ``landed``, ``failed``):
  looked up in ``EVENT_TABLE``; an event that does not fit is logged and ignored (the returned
  ``Transition`` says so), never raised: the fleet is the truth about the aircraft.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum

from daemon.errors import CommandRejected

log = logging.getLogger(__name__)


class MissionState(StrEnum):
    IDLE = "IDLE"
    PLANNING = "PLANNING"
    PLANNED = "PLANNED"
    PREFLIGHT = "PREFLIGHT"
    TAKEOFF = "TAKEOFF"
    EXECUTING = "EXECUTING"
    PAUSED = "PAUSED"
    RETURNING = "RETURNING"
    RECOVERING = "RECOVERING"
    SWAP = "SWAP"
    LANDED = "LANDED"
    ABORTED = "ABORTED"
    FAILED = "FAILED"


S = MissionState
VERBS = ("plan", "start", "pause", "resume", "abort", "return", "land", "drop", "next_sortie")
TERMINAL = frozenset({S.LANDED, S.ABORTED, S.FAILED})
#: States in which vehicles may be armed or flying (a signal must bring them down).
FLYING = frozenset({S.PREFLIGHT, S.TAKEOFF, S.EXECUTING, S.PAUSED, S.RETURNING,
                    S.RECOVERING, S.SWAP})
_IDLE_LIKE = frozenset({S.IDLE, S.PLANNED, *TERMINAL})

# (state, verb) -> next state. Absent pairs are refused with REFUSAL_REASONS[verb].
COMMAND_TABLE: dict[tuple[MissionState, str], MissionState] = {
    **{(st, "plan"): S.PLANNING for st in _IDLE_LIKE},
    (S.PLANNED, "start"): S.PREFLIGHT,
    (S.EXECUTING, "pause"): S.PAUSED,
    (S.PAUSED, "resume"): S.EXECUTING,
    # a vehicle leaves; the others fly on (fleet.mission.dropout)
    (S.EXECUTING, "drop"): S.EXECUTING,
    (S.PAUSED, "drop"): S.PAUSED,
    (S.SWAP, "resume"): S.PREFLIGHT,  # the next sortie (fleet.mission.sorties)
    (S.SWAP, "next_sortie"): S.PREFLIGHT,  # the same, by its own name (no pause_id)
    (S.SWAP, "abort"): S.RETURNING,
    (S.SWAP, "land"): S.RETURNING,
    (S.PLANNING, "abort"): S.IDLE,  # cancels the planning run (the worker process is stopped)
    **{(st, "abort"): S.RETURNING for st in (S.PREFLIGHT, S.TAKEOFF, S.EXECUTING, S.PAUSED,
                                             S.RECOVERING)},
    **{(st, "return"): S.RETURNING for st in (S.TAKEOFF, S.EXECUTING, S.PAUSED, S.RECOVERING)},
    **{(st, "land"): S.RETURNING for st in (S.TAKEOFF, S.EXECUTING, S.PAUSED, S.RETURNING,
                                            S.RECOVERING)},
}

REFUSAL_REASONS: dict[str, str] = {
    "plan": "can only plan while no mission is planning or flying",
    "start": "needs a finished plan and no mission in progress (state PLANNED)",
    "pause": "can only pause an executing mission",
    "resume": "can only resume a paused mission (or one in SWAP between sorties)",
    "abort": "nothing to abort: no mission is planning, preparing or flying (or it is already "
             "returning)",
    "return": "can only return home while the fleet is flying the mission",
    "land": "can only land while the fleet is in the air",
    "drop": "can only drop a vehicle while the mission is executing or paused",
    "next_sortie": "only between two sorties (state SWAP)",
}

_ACTIVE = (S.PREFLIGHT, S.TAKEOFF, S.EXECUTING, S.PAUSED, S.RETURNING, S.RECOVERING, S.SWAP)

# (state, event) -> next state.
EVENT_TABLE: dict[tuple[MissionState, str], MissionState] = {
    (S.PLANNING, "planned"): S.PLANNED,
    (S.IDLE, "recovering"): S.RECOVERING,  # an unfinished mission found at start-up
    (S.RECOVERING, "returning"): S.RETURNING,
    (S.RECOVERING, "swap"): S.SWAP,  # continued between sorties (daemon.service.swap_recovery)
    (S.PLANNING, "plan_failed"): S.FAILED,
    (S.PREFLIGHT, "takeoff"): S.TAKEOFF,
    (S.TAKEOFF, "executing"): S.EXECUTING,
    (S.PAUSED, "executing"): S.EXECUTING,
    (S.EXECUTING, "paused"): S.PAUSED,  # the fleet paused itself (separation, fence, lost link)
    (S.TAKEOFF, "paused"): S.PAUSED,
    **{(st, "returning"): S.RETURNING for st in (S.TAKEOFF, S.EXECUTING, S.PAUSED)},
    # a sortie landed (the fleet's landing shows as RETURNING), or a preflight failed in SWAP
    **{(st, "swap"): S.SWAP for st in (S.RETURNING, S.EXECUTING, S.PREFLIGHT, S.TAKEOFF)},
    (S.SWAP, "takeoff"): S.TAKEOFF,
    **{(st, "failed"): S.FAILED for st in _ACTIVE},
    **{(st, "landed"): S.LANDED for st in _ACTIVE},
    **{(st, "aborted"): S.ABORTED for st in _ACTIVE},
}
EVENTS = tuple(sorted({e for _, e in EVENT_TABLE}))


@dataclass(frozen=True)
class Transition:
    """What happened: ``applied`` False means the input did not fit and nothing changed."""

    before: MissionState
    after: MissionState
    trigger: str
    applied: bool
    reason: str = ""
    state_seq: int = 0  # the ``StateMachine.state_seq`` of ``after``


@dataclass
class StateMachine:
    """The mission state with its guards. ``clock`` gives wall time for ``since_unix``.

    ``state_seq`` numbers the states: 0 for the initial one, +1 at every change of ``state``.
    It goes on the wire with the state (``state_seq`` of the status and of every event), so a
    client can order what the status and the events say about the state (they travel on
    different keys and may arrive in either order)."""

    clock: Callable[[], float] = time.time
    state: MissionState = S.IDLE
    reason: str = ""
    aborting: bool = False
    since_unix: float = field(default=0.0)
    state_seq: int = 0
    history: list[Transition] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.since_unix = self.clock()

    def check(self, verb: str) -> MissionState:
        """The state ``verb`` would lead to; raises ``CommandRejected`` if it does not fit."""
        if verb not in VERBS:
            raise CommandRejected(verb, f"unknown command; known: {', '.join(VERBS)}",
                                  self.state.value)
        nxt = COMMAND_TABLE.get((self.state, verb))
        if nxt is None:
            raise CommandRejected(verb, REFUSAL_REASONS[verb], self.state.value)
        return nxt

    def command(self, verb: str, reason: str = "") -> Transition:
        """Apply an operator command or raise ``CommandRejected`` (state unchanged)."""
        nxt = self.check(verb)
        aborting = (verb == "abort" and nxt is S.RETURNING) or (
            self.aborting and nxt is S.RETURNING)
        return self._move(nxt, verb, reason or f"command {verb}", aborting=aborting)

    def after(self, name: str) -> MissionState | None:
        """The state the internal event ``name`` would move to now (None: it does not fit);
        changes nothing."""
        nxt = EVENT_TABLE.get((self.state, name))
        if name == "landed" and self.aborting and nxt is S.LANDED:
            nxt = S.ABORTED
        return nxt

    def event(self, name: str, reason: str = "") -> Transition:
        """Apply an internal event; one that does not fit changes nothing (logged)."""
        nxt = self.after(name)
        if nxt is None:
            if name not in EVENTS:
                raise ValueError(f"unknown state-machine event {name!r}")
            log.debug("event %s ignored in state %s", name, self.state.value)
            return Transition(self.state, self.state, name, False,
                              f"event {name} does not apply in state {self.state.value}",
                              self.state_seq)
        return self._move(nxt, name, reason or name,
                          aborting=self.aborting and nxt in (S.RETURNING, S.PAUSED))

    def _move(self, nxt: MissionState, trigger: str, reason: str, aborting: bool) -> Transition:
        before = self.state
        if nxt is not before:
            self.state_seq += 1
        tr = Transition(before, nxt, trigger, True, reason, self.state_seq)
        self.state = nxt
        self.reason = reason
        self.aborting = aborting
        if nxt is not before:
            self.since_unix = self.clock()
            log.info("mission state %s -> %s (%s)", before.value, nxt.value, reason)
        self.history.append(tr)
        del self.history[:-200]
        return tr

    @property
    def flying(self) -> bool:
        return self.state in FLYING


# Fleet phase (fleet.mission.fleet_mission.FleetMission.phase) -> state-machine event.
PHASE_EVENTS: dict[str, str | None] = {
    "idle": None,
    "connecting": None,
    "recovering": None,  # the daemon moves to RECOVERING itself (daemon.service.recovery)
    "preflight": None,
    "takeoff": "takeoff",
    "executing": "executing",
    "paused": "paused",
    "returning": "returning",
    "landing": "returning",
    "landed": "landed",
    "swap": "swap",
    "aborted": "aborted",
    "failed": "failed",
}


def vehicle_state(v: dict[str, object]) -> str:
    """A per-vehicle state word from a FleetMission snapshot entry.

    Uses the fleet's own ``state`` when it gives one; otherwise derives it:
    ``lost`` (no link), ``in_air``/``offboard``/``hold``/``landing``/``returning`` from the flight
    mode, ``armed``, ``on_ground``.
    """
    given = v.get("state")
    if isinstance(given, str) and given:
        return given
    if v.get("link_ok") is False:
        return "lost"
    mode = str(v.get("flight_mode") or "").lower()
    if v.get("in_air"):
        for word in ("offboard", "hold", "land", "return", "takeoff"):
            if word in mode:
                return {"land": "landing", "return": "returning"}.get(word, word)
        return "in_air"
    if v.get("armed"):
        return "armed"
    return "on_ground"
