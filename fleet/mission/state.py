"""The fleet mission's phase, an enum with its transition table (like ``daemon.service.state``).

Phases of ``fleet.mission.fleet_mission.FleetMission`` (``phase``)::

    IDLE -> CONNECTING -> PREFLIGHT -> TAKEOFF -> EXECUTING <-> PAUSED -> RETURNING -> LANDING
         -> LANDED / ABORTED,   and FAILED from every phase that is not terminal
    IDLE -> RECOVERING -> RETURNING / LANDING          (fleet.mission.recovery, after a ground
    crash)
    LANDING -> SWAP -> PREFLIGHT -> TAKEOFF ...   (the next sortie, fleet.mission.sorties; a failed
               SWAP <- PREFLIGHT                   preflight goes back), SWAP -> LANDED / ABORTED

TAKEOFF, EXECUTING and PAUSED may go to RETURNING (abort / return home / the safe end's planned
return) or straight to LANDING (land now). LANDED, ABORTED and FAILED are terminal: nothing
leaves them. ``FleetMission.set_phase`` is the one place the phase is set; it refuses a move
that is not in ``PHASE_TRANSITIONS`` with ``IllegalPhaseTransition`` (a bug in the caller: the
phase stays as it was). Setting the phase it already has is a no-op.
"""

from __future__ import annotations

from enum import StrEnum

from fleet.errors import FleetError


class FleetPhase(StrEnum):
    IDLE = "idle"
    CONNECTING = "connecting"
    PREFLIGHT = "preflight"
    TAKEOFF = "takeoff"
    EXECUTING = "executing"
    PAUSED = "paused"
    RETURNING = "returning"
    LANDING = "landing"
    LANDED = "landed"
    ABORTED = "aborted"
    FAILED = "failed"
    RECOVERING = "recovering"
    # between two sorties: every vehicle disarmed on the ground (fleet.mission.sorties)
    SWAP = "swap"

    @property
    def terminal(self) -> bool:
        return self in TERMINAL_PHASES


P = FleetPhase
TERMINAL_PHASES = frozenset({P.LANDED, P.ABORTED, P.FAILED})
#: phases in which the vehicles may be armed or flying under this mission
_AIRBORNE_PHASES = frozenset({P.TAKEOFF, P.EXECUTING, P.PAUSED, P.RETURNING, P.LANDING,
                             P.RECOVERING})
#: phases after which ``abort`` / ``return`` / ``land`` have nothing to do
_ENDED_PHASES = frozenset({P.IDLE, *TERMINAL_PHASES})

_NEXT: dict[FleetPhase, frozenset[FleetPhase]] = {
    P.IDLE: frozenset({P.CONNECTING, P.RECOVERING}),
    P.CONNECTING: frozenset({P.PREFLIGHT}),
    P.PREFLIGHT: frozenset({P.TAKEOFF, P.SWAP}),
    P.TAKEOFF: frozenset({P.EXECUTING, P.RETURNING, P.LANDING}),
    P.EXECUTING: frozenset({P.PAUSED, P.RETURNING, P.LANDING}),
    P.PAUSED: frozenset({P.EXECUTING, P.RETURNING, P.LANDING}),
    P.RETURNING: frozenset({P.LANDING}),
    P.LANDING: frozenset({P.LANDED, P.ABORTED, P.SWAP}),
    P.SWAP: frozenset({P.PREFLIGHT, P.LANDED, P.ABORTED}),
    P.RECOVERING: frozenset({P.RETURNING, P.LANDING}),
}
#: phase -> the phases it may move to (FAILED from every non-terminal phase; none from terminal)
PHASE_TRANSITIONS: dict[FleetPhase, frozenset[FleetPhase]] = {
    p: frozenset() if p in TERMINAL_PHASES else _NEXT[p] | {P.FAILED} for p in FleetPhase
}


class IllegalPhaseTransition(FleetError):
    """A move between two phases that ``PHASE_TRANSITIONS`` does not allow."""

    def __init__(self, before: FleetPhase, after: FleetPhase) -> None:
        allowed = ", ".join(sorted(PHASE_TRANSITIONS[before])) or "none (terminal)"
        super().__init__(f"illegal fleet phase transition {before} -> {after} "
                         f"(allowed from {before}: {allowed})")
        self.before = before
        self.after = after


def check_transition(before: FleetPhase, after: str) -> FleetPhase:
    """``after`` as a ``FleetPhase`` when ``before -> after`` is allowed (or the same phase);
    ``ValueError`` for an unknown phase name, ``IllegalPhaseTransition`` for a refused move."""
    nxt = FleetPhase(after)
    if nxt is not before and nxt not in PHASE_TRANSITIONS[before]:
        raise IllegalPhaseTransition(before, nxt)
    return nxt
