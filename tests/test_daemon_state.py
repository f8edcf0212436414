"""The mission state machine: every (state, command) and (state, event) pair, exhaustively."""

from __future__ import annotations

import itertools

import pytest

from daemon.errors import CommandRejected
from daemon.service import (
    COMMAND_TABLE,
    EVENT_TABLE,
    EVENTS,
    FLYING,
    PHASE_EVENTS,
    REFUSAL_REASONS,
    TERMINAL,
    VERBS,
    MissionState,
    StateMachine,
    vehicle_state,
)

S = MissionState
ALL = list(MissionState)


def machine_in(state: MissionState, aborting: bool = False) -> StateMachine:
    sm = StateMachine(clock=lambda: 100.0)
    sm.state = state
    sm.aborting = aborting
    return sm


@pytest.mark.parametrize(("state", "verb"), list(itertools.product(ALL, VERBS)))
def test_every_command_in_every_state(state: MissionState, verb: str) -> None:
    sm = machine_in(state)
    expected = COMMAND_TABLE.get((state, verb))
    if expected is None:
        with pytest.raises(CommandRejected) as info:
            sm.command(verb)
        assert info.value.verb == verb
        assert info.value.state == state.value
        assert REFUSAL_REASONS[verb] in str(info.value)
        assert sm.state is state and sm.history == []  # nothing changed
    else:
        tr = sm.command(verb)
        assert tr.applied and tr.before is state and tr.after is expected
        assert sm.state is expected


@pytest.mark.parametrize(("state", "event"), list(itertools.product(ALL, EVENTS)))
def test_every_event_in_every_state(state: MissionState, event: str) -> None:
    sm = machine_in(state)
    expected = EVENT_TABLE.get((state, event))
    tr = sm.event(event)
    if expected is None:
        assert not tr.applied and sm.state is state and sm.history == []
    else:
        assert tr.applied and sm.state is expected


def test_unknown_verb_and_event() -> None:
    sm = StateMachine()
    with pytest.raises(CommandRejected, match="unknown command"):
        sm.command("selfdestruct")
    with pytest.raises(ValueError, match="unknown state-machine event"):
        sm.event("bogus")
    assert sm.state is S.IDLE


def test_nominal_path_and_timestamps() -> None:
    t = iter(range(100))
    sm = StateMachine(clock=lambda: float(next(t)))
    sm.command("plan")
    sm.event("planned")
    sm.command("start")
    for ev in ("takeoff", "executing"):
        sm.event(ev)
    sm.command("pause")
    sm.command("resume")
    sm.event("returning")
    sm.event("landed")
    assert [h.after for h in sm.history] == [
        S.PLANNING, S.PLANNED, S.PREFLIGHT, S.TAKEOFF, S.EXECUTING, S.PAUSED, S.EXECUTING,
        S.RETURNING, S.LANDED]
    assert sm.since_unix > 0


def test_abort_ends_in_aborted_not_landed() -> None:
    sm = machine_in(S.EXECUTING)
    sm.command("abort")
    assert sm.state is S.RETURNING and sm.aborting
    sm.event("returning")  # fleet phase: not applicable in RETURNING, still aborting
    sm.command("land")  # land while aborting keeps the abort
    assert sm.aborting
    sm.event("landed")
    assert sm.state is S.ABORTED
    # a new plan afterwards is fine and clears the flag
    sm.command("plan")
    assert sm.state is S.PLANNING and not sm.aborting


def test_abort_refused_twice_and_when_idle() -> None:
    sm = machine_in(S.RETURNING, aborting=True)
    with pytest.raises(CommandRejected, match="nothing to abort"):
        sm.command("abort")
    with pytest.raises(CommandRejected):
        machine_in(S.IDLE).command("abort")


def test_tables_are_consistent() -> None:
    for (st, _), nxt in {**COMMAND_TABLE, **EVENT_TABLE}.items():
        assert st in ALL and nxt in ALL
    assert not any((st, v) in COMMAND_TABLE for st in TERMINAL for v in VERBS if v != "plan")
    assert FLYING.isdisjoint(TERMINAL)
    for ev in PHASE_EVENTS.values():
        assert ev is None or ev in EVENTS


@pytest.mark.parametrize(("v", "word"), [
    ({"link_ok": False, "in_air": True}, "lost"),
    ({"link_ok": True, "in_air": True, "flight_mode": "OFFBOARD"}, "offboard"),
    ({"link_ok": True, "in_air": True, "flight_mode": "HOLD"}, "hold"),
    ({"link_ok": True, "in_air": True, "flight_mode": "LAND"}, "landing"),
    ({"link_ok": True, "in_air": True, "flight_mode": "RETURN_TO_LAUNCH"}, "returning"),
    ({"link_ok": True, "in_air": True, "flight_mode": "POSCTL"}, "in_air"),
    ({"link_ok": True, "in_air": False, "armed": True}, "armed"),
    ({"link_ok": True, "in_air": False, "armed": False}, "on_ground"),
    ({"state": "custom"}, "custom"),
])
def test_vehicle_state_words(v: dict[str, object], word: str) -> None:
    assert vehicle_state(v) == word


def test_recovery_path() -> None:
    """A restarted daemon recovering an unfinished mission: IDLE -> RECOVERING -> RETURNING ->
    LANDED (return / land) or ABORTED (abort); nothing else is accepted meanwhile."""
    sm = StateMachine(clock=lambda: 1.0)
    assert sm.event("recovering").after is S.RECOVERING and sm.flying
    for verb in ("plan", "start", "pause", "resume"):
        with pytest.raises(CommandRejected):
            sm.command(verb)
    assert sm.command("return").after is S.RETURNING
    assert sm.event("landed").after is S.LANDED
    for verb, end in (("land", S.LANDED), ("abort", S.ABORTED)):
        sm = machine_in(S.RECOVERING)
        assert sm.command(verb).after is S.RETURNING
        assert sm.aborting is (verb == "abort")
        assert sm.event("landed").after is end
    sm = machine_in(S.RECOVERING)  # every vehicle was down already
    assert sm.event("landed").after is S.LANDED
    assert PHASE_EVENTS["recovering"] is None
