"""The fleet mission's phase table (fleet.mission.state) and the one place that applies it
(``MissionCore.set_phase``), on a real FleetMission object built from a planned mission (no
vehicle is connected: setting the phase needs none)."""

from __future__ import annotations

import math
from collections import deque
from itertools import product

import pytest
from fly_helpers import fleet_for, safety, synthetic_plan, tolerances

from fleet.errors import FleetError
from fleet.mission import (
    PHASE_TRANSITIONS,
    TERMINAL_PHASES,
    FleetMission,
    FleetPhase,
    FleetSnapshot,
    IllegalPhaseTransition,
    MissionHandle,
    check_transition,
)

P = FleetPhase


def _reachable(start: FleetPhase) -> set[FleetPhase]:
    seen, todo = {start}, deque([start])
    while todo:
        for nxt in PHASE_TRANSITIONS[todo.popleft()]:
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    return seen


def test_every_phase_is_reachable_from_idle_and_every_run_can_end() -> None:
    assert _reachable(P.IDLE) == set(FleetPhase)
    for p in FleetPhase:  # from every phase some terminal phase is reachable
        assert _reachable(p) & TERMINAL_PHASES, p


def test_terminal_phases_are_terminal_and_every_other_phase_may_fail() -> None:
    assert {P.LANDED, P.ABORTED, P.FAILED} == TERMINAL_PHASES
    for p in FleetPhase:
        assert p.terminal == (p in TERMINAL_PHASES)
        if p.terminal:
            assert PHASE_TRANSITIONS[p] == frozenset()
        else:
            assert P.FAILED in PHASE_TRANSITIONS[p]
    # the flown sequence, the recovery sequence and the interruptions
    for a, b in [(P.IDLE, P.CONNECTING), (P.CONNECTING, P.PREFLIGHT), (P.PREFLIGHT, P.TAKEOFF),
                 (P.TAKEOFF, P.EXECUTING), (P.EXECUTING, P.PAUSED), (P.PAUSED, P.EXECUTING),
                 (P.EXECUTING, P.RETURNING), (P.TAKEOFF, P.LANDING), (P.RETURNING, P.LANDING),
                 (P.LANDING, P.LANDED), (P.LANDING, P.ABORTED), (P.IDLE, P.RECOVERING),
                 (P.RECOVERING, P.RETURNING), (P.RECOVERING, P.LANDING),
                 (P.LANDING, P.SWAP), (P.SWAP, P.PREFLIGHT), (P.PREFLIGHT, P.SWAP),
                 (P.SWAP, P.LANDED), (P.SWAP, P.ABORTED)]:
        assert b in PHASE_TRANSITIONS[a], (a, b)
    # no landing vehicle is sent back up, nothing skips the preflight, nothing leaves an end
    for a, b in [(P.LANDING, P.RETURNING), (P.LANDING, P.EXECUTING), (P.RETURNING, P.EXECUTING),
                 (P.CONNECTING, P.TAKEOFF), (P.IDLE, P.EXECUTING), (P.LANDED, P.LANDING),
                 (P.FAILED, P.LANDING), (P.ABORTED, P.IDLE), (P.SWAP, P.TAKEOFF)]:
        assert b not in PHASE_TRANSITIONS[a], (a, b)


def test_set_phase_applies_the_table_and_refuses_every_illegal_move() -> None:
    m = _mission()
    events: list[str] = []
    m.on_event.append(lambda ev: events.append(ev.kind))
    for before, after in product(FleetPhase, FleetPhase):
        m._phase = before  # the test places the mission in each phase
        if after is before or after in PHASE_TRANSITIONS[before]:
            m.set_phase(after.value)  # names work as well as members
            assert m.phase is after
            assert check_transition(before, after) is after
        else:
            with pytest.raises(IllegalPhaseTransition) as err:
                m.set_phase(after)
            assert m.phase is before, "a refused move changes nothing"
            assert isinstance(err.value, FleetError)
            assert (err.value.before, err.value.after) == (before, after)
            assert f"{before} -> {after}" in str(err.value)
    n = events.count("phase")
    m._phase = P.EXECUTING
    m.set_phase(P.EXECUTING)  # the phase it has: no event
    assert events.count("phase") == n
    with pytest.raises(ValueError):
        m.set_phase("hovering")


def test_the_mission_is_a_mission_handle_with_a_typed_snapshot() -> None:
    m = _mission()
    assert isinstance(m, MissionHandle)
    snap = m.fleet_snapshot()
    assert isinstance(snap, FleetSnapshot) and snap.phase is P.IDLE
    assert set(snap.vehicles) == set(m.ids) and snap.all_on_ground
    assert snap.captures_planned == m.captures.planned and snap.captures_taken == 0
    wire = m.snapshot()
    assert wire == snap.as_dict() and wire["phase"] == "idle"
    assert set(wire["vehicles"]["uav1"]) == {
        "pos_enu", "vel_enu", "lat", "lon", "alt", "yaw_rad", "battery_pct", "flight_mode",
        "armed", "in_air", "link_ok", "tracking_error_m", "captures_done",
        "captures_planned", "stream"}
    with pytest.raises(AttributeError):
        snap.phase = P.FAILED  # type: ignore[misc]



def test_the_handle_gives_the_daemon_what_it_reads_of_the_vehicles() -> None:
    """What the daemon reads of the vehicles comes through the handle: the recovery report
    from the snapshot (the form of fleet.mission.recovery.vehicle_report, which reads the
    vehicle), the position ages, the re-planner slot."""
    from fleet.mission import vehicle_report

    m = _mission()
    snap = m.fleet_snapshot()
    for vid in m.ids:
        read = vehicle_report(m.vehicles[vid])  # NaN where no value yet: null on the wire
        assert snap.vehicles[vid].recovery_report() == {
            k: None if isinstance(v, float) and math.isnan(v) else v for k, v in read.items()}
        assert snap.vehicles[vid].recovery_report()["state"] == "not connected"
    assert m.position_ages_s() == {vid: float("inf") for vid in m.ids}
    assert m.replanner is None

def test_per_vehicle_views_write_the_vehicle_run() -> None:
    m = _mission()
    m.stream["uav1"] = "plan"
    m.offboard_ok.add("uav1")
    m.held_by_us.update(["uav2"])
    assert m.runs["uav1"].stream == "plan" and m.runs["uav1"].offboard_ok
    assert m.runs["uav2"].held_by_us and set(m.held_by_us) == {"uav2"}
    assert dict(m.stream) == {"uav1": "plan", "uav2": None}
    assert "uav1" not in m.hover_enu and dict(m.failsafe_held) == {}
    m.failsafe_held["uav2"] = "HOLD"
    assert m.runs["uav2"].failsafe_mode == "HOLD"
    del m.failsafe_held["uav2"]
    assert m.runs["uav2"].failsafe_mode is None
    m.stop_stream("uav1")
    assert m.runs["uav1"].stream is None and "uav1" not in m.offboard_ok


def _mission() -> FleetMission:
    return FleetMission(synthetic_plan(2), fleet_for(2, 14540), tolerances(), safety())


def test_phase_functions_touch_only_the_missions_public_state() -> None:
    """The functions of the mission (their parameter ``m``) read and write no ``m._private``."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "fleet"
    files = ["mission/phases.py", "mission/connect.py", "mission/sequence.py",
             "mission/watch.py", "mission/report.py", "stream/feedforward.py",
             "mission/rejoin.py", "mission/recovery.py", "mission/sorties.py",
             "mission/dropout.py"]
    bad = []
    for name in files:
        tree = ast.parse((root / name).read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) \
                    and node.value.id == "m" and node.attr.startswith("_"):
                bad.append(f"fleet/{name}:{node.lineno} m.{node.attr}")
    assert not bad, bad
