"""The daemon's SWAP state between two sorties (issue 14, part 1; fleet.mission.sorties): reached
when a
sortie has landed, resume flies the next sortie (through PREFLIGHT, back to SWAP when that
preflight fails), land / abort end the mission there; SWAP counts as a mission in progress."""

from __future__ import annotations

import pytest

from daemon.errors import CommandRejected
from daemon.service import FLYING, PHASE_EVENTS, MissionState, StateMachine

S = MissionState




def test_a_landed_sortie_waits_in_swap_and_resume_flies_the_next() -> None:
    sm = StateMachine(clock=lambda: 0.0)
    sm.state = S.PLANNING
    sm.event("planned")
    sm.command("start")
    for phase in ("takeoff", "executing", "landing", "swap"):
        sm.event(str(PHASE_EVENTS[phase]))
    assert sm.state is S.SWAP and sm.flying and S.SWAP in FLYING
    with pytest.raises(CommandRejected):
        sm.command("plan")  # a mission is in progress
    with pytest.raises(CommandRejected):
        sm.command("pause")
    sm.command("resume")
    assert sm.state is S.PREFLIGHT
    sm.event("swap")  # the preflight of the next sortie failed: back to SWAP
    assert sm.state is S.SWAP
    sm.command("resume")
    for phase in ("takeoff", "executing", "landing", "landed"):
        sm.event(str(PHASE_EVENTS[phase]))
    assert sm.state is S.LANDED


@pytest.mark.parametrize(("verb", "fleet_phase", "final"),
                         [("land", "landed", S.LANDED), ("abort", "aborted", S.ABORTED),
                          ("abort", "landed", S.ABORTED)])
def test_land_or_abort_in_swap_end_the_mission(verb: str, fleet_phase: str,
                                                final: MissionState) -> None:
    sm = StateMachine(clock=lambda: 0.0)
    sm.state = S.PLANNING
    sm.event("planned")
    sm.command("start")
    for phase in ("takeoff", "executing", "landing", "swap"):
        sm.event(str(PHASE_EVENTS[phase]))
    sm.command(verb)
    assert sm.state is S.RETURNING
    sm.event(str(PHASE_EVENTS[fleet_phase]))
    assert sm.state is final
