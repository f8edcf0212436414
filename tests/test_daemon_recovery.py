"""A crashed ground station is recovered, against real processes: the daemon in its own process,
the simulated fleet, real MAVSDK over UDP and real zenoh sessions on loopback.

SIGKILL mid-flight: the vehicles hold on their own (offboard-loss failsafe), clients see the
liveliness loss; a restarted daemon goes RECOVERING, reconnects to the mission's vehicles and
reports each one's state, refuses plan/start, accepts ``return``: every vehicle flies its return
legs, lands and disarms, and the mission directory holds both runs' records intact (run 1 byte
for byte, run 2 appended and tagged), with the summary of the recovered run.

In virtual time, against the daemon's controllers (tests/test_vt_daemon_recovery.py): the link
drop of a vehicle in flight (failsafe hold, pause, resume, rejoin), an RC pilot's Hold that
resume cannot lift, the same recovery of the vehicles in the air, and a daemon killed in SWAP.
"""

from __future__ import annotations

import signal
from pathlib import Path

import pytest
from daemon_helpers import (
    assert_recovered_records,
    daemon_config,
    free_tcp_port,
    free_udp_base,
    sim_fleet,
)
from daemon_waits import (
    COMMAND_GUARD_S,
    TAKEOFF_GUARD_S,
    client_for,
    daemon_gone,
    mission_time_s,
    start_flying,
    vehicles_alive,
    wait_daemon_up,
)
from process_helpers import children_of, running_daemon, wait_gone
from sim_helpers import GUARD_SCALE

from daemon.ground import StatusTracker

# the timeout is a hang guard: ~2 min on an idle machine, more beside busy loops
pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]
RECORDS = ("events.jsonl", "telemetry-uav1.jsonl", "telemetry-uav2.jsonl")


def test_sigkill_mid_flight_restart_recovers_and_returns(tmp_path: Path) -> None:
    zport, ubase = free_tcp_port(), free_udp_base(2)
    # the dead-man is not under test here: on this shared 2-core machine a 0.5 s stall of the
    # daemon's loop happens, and a dead-man Hold during the return legs waits for the operator
    cfg = daemon_config(tmp_path, zport, ubase, n=2, flight={"deadman_stall_s": 2.0})
    # daemon_helpers' quick profile: with it, state.json once ended "returning" after the
    # recovered run landed (the terminal state was skipped once the summary was written); the
    # daemon now writes the terminal state before the summary (Publisher.write_final_state)
    with sim_fleet(2, ubase) as sim, \
            client_for(zport) as c:
        tr = StatusTracker(c).start()
        with running_daemon(cfg, tmp_path / "daemon1.log") as d:
            start_flying(c, tr, d)
            assert tr.wait_for(lambda t: mission_time_s(t) > 1.0, COMMAND_GUARD_S), tr.latest
            # the link drop / failsafe hold / resume and RC-pilot hold scenario that ran here
            # before the kill: tests/test_vt_daemon_recovery.py (the daemon's controllers, in
            # virtual time)
            st1 = c.status()
            mt, mid = st1["mission_time_s"], st1["mission_id"]
            assert d.proc is not None
            workers = children_of(d.proc.pid)  # the planning worker process
            assert workers, "no planning worker process"
            d.signal(signal.SIGKILL)
            d.wait(30)  # woken by its exit
            # clients see the liveliness loss (how fast: bench/bench_daemon.py, lease 2000 ms)
            assert tr.wait_for(daemon_gone, 60), tr.liveliness
            # and the vehicles' tokens (the DELETE events of the dead daemon's session)
            assert tr.wait_for(lambda t: not vehicles_alive(t), 30), tr.liveliness
            # the planning worker does not outlive its daemon (woken by the workers' exits)
            assert wait_gone(workers, 30), workers
        # the vehicles hold on their own (offboard loss failsafe), still in the air
        assert sim.wait_until(lambda: all(sim.vehicle(k + 1).true_state().mode.name in
                                          ("HOLD", "LOITER", "AUTO_LOITER")
                                          for k in range(2)), GUARD_SCALE * 15), \
            [sim.vehicle(k + 1).true_state().mode for k in range(2)]
        assert all(sim.vehicle(k + 1).true_state().in_air for k in range(2))
        mdir = tmp_path / "missions" / mid
        run1 = {name: (mdir / name).read_bytes() for name in RECORDS}
        assert all(run1.values()), {k: len(v) for k, v in run1.items()}
        assert not (mdir / "summary.json").exists()

        # a restarted daemon recovers the mission: RECOVERING, vehicles reconnected and reported
        n_states = len(tr.states)
        with running_daemon(cfg, tmp_path / "daemon2.log") as d2:
            wait_daemon_up(tr, d2)

            def recovered(s: dict | None) -> bool:
                return bool(s) and s["state"] == "RECOVERING" and all(
                    v["connected"] and v["in_air"] and v["state"] == "hold"
                    for v in s["vehicles"].values())

            # the recovered state in a published status (the tracker follows the new daemon)
            assert tr.wait_for(lambda t: recovered(t.latest), 120), (tr.latest,
                                                                     d2.output()[-3000:])
            st = c.status()
            assert st["mission_id"] == mid and st["fleet_phase"] == "recovering"
            assert st["recovery"]["active"] and st["recovery"]["run"] == 2
            assert st["recovery"]["interrupted_state"] in ("EXECUTING", "PAUSED")
            assert st["recovery"]["interrupted_mission_time_s"] >= mt - 1.0
            assert set(st["recovery"]["vehicles"]) == {"uav1", "uav2"}
            assert [u["mission_id"] for u in st["unfinished"]] == [mid]
            # the recovery event reaches clients once they are matched (see
            # daemon.service.publishing)
            assert tr.wait_for(lambda t: any(e["kind"] == "recovery" for e in t.events), 10)
            # nothing is streamed meanwhile: the vehicles stay in their failsafe Hold
            assert all(sim.vehicle(k + 1).true_state().mode.name in ("HOLD", "LOITER")
                       for k in range(2))
            for verb in ("plan", "start", "pause", "resume"):
                r = c.command(verb)
                assert not r.ok and r.state == "RECOVERING", (verb, r)

            r = c.command("return", {"reason": "recover the fleet"})
            assert r.ok and r.state == "RETURNING", r
            assert tr.wait_state("LANDED", TAKEOFF_GUARD_S), (tr.states, d2.output()[-3000:])
            assert tr.states[n_states:][-3:] == ["RECOVERING", "RETURNING", "LANDED"], \
                tr.states
            for k in range(2):
                ts = sim.vehicle(k + 1).true_state()
                assert not ts.in_air and not ts.armed, ts
                # the planned return legs: down at its launch point (its home, NED origin)
                assert float((ts.pos_ned[:2] ** 2).sum() ** 0.5) < 1.5, ts.pos_ned
            assert tr.wait_for(lambda t: (t.latest or {}).get("unfinished") == [], 30), \
                tr.latest

        # both runs' records: run 1 untouched (a prefix of each file), run 2 appended
        assert_recovered_records(mdir, run1)
