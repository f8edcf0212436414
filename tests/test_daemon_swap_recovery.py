"""A daemon killed (SIGKILL) in SWAP, between two sorties, comes back into SWAP and flies the
next sortie (issue 14; daemon.service.swap_recovery, fleet.mission.sortie_resume), against real
processes: the daemon in its own process, the simulated fleet, real MAVSDK over UDP and real
zenoh on loopback.

Two vehicles fly sortie 1 of a mission split for a small battery (tests/sortie_helpers.py,
planned by the daemon's worker), land and wait in SWAP; the daemon is killed there. A restarted
daemon goes RECOVERING -> SWAP with the mission, its next sortie and its mission clock in the
status, refuses ``start``, and ``next_sortie`` flies sortie 2: the capture manifest numbers on
from sortie 1's rows, sortie 2's captures come later on the same mission clock, the mission
lands and its summary covers both sorties (run 2, recovered)."""

from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest
from daemon_helpers import (
    DAEMON_UP_GUARD_S,
    client_for,
    daemon_config,
    free_tcp_port,
    free_udp_base,
    running_daemon,
    sim_fleet,
    wait_until,
)

from daemon.ground import StatusTracker

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]


def _captures(mdir: Path) -> list[dict]:
    return json.loads((mdir / "captures.json").read_text())["captures"]


def test_sigkill_in_swap_restarts_into_swap_and_flies_the_next_sortie(tmp_path: Path) -> None:
    zport, ubase = free_tcp_port(), free_udp_base(2)
    cfg = daemon_config(tmp_path, zport, ubase, n=2,
                        worker="sortie_helpers:sortie_plan_worker",
                        flight={"deadman_stall_s": 2.0})
    with sim_fleet(2, ubase) as sim, client_for(zport) as c:
        tr = StatusTracker(c).start()
        with running_daemon(cfg, tmp_path / "daemon1.log") as d:
            assert wait_until(lambda: c.daemon_alive(0.5), DAEMON_UP_GUARD_S), d.output()[-2000:]
            assert tr.wait_for(lambda t: t.latest is not None, 10)
            assert c.command("plan", {"request_id": "plan-1"}).ok
            assert tr.wait_state("PLANNED", 60), (tr.states, d.output()[-2000:])
            assert c.command("start").ok
            assert tr.wait_state("SWAP", 150), (tr.states, d.output()[-3000:])
            st1 = c.status()
            mid = st1["mission_id"]
            mdir = tmp_path / "missions" / mid
            assert wait_until(lambda: (mdir / "sorties.json").exists(), DAEMON_UP_GUARD_S)
            rec = json.loads((mdir / "sorties.json").read_text())
            rows1 = _captures(mdir)
            assert rec["next_sortie"] == 2 and rec["sorties"] == 2 and rows1
            assert rec["captures_recorded"] == len(rows1)
            assert all(not sim.vehicle(k + 1).true_state().armed for k in range(2))
            d.signal(signal.SIGKILL)
            d.wait(10)
        assert not (mdir / "summary.json").exists()

        n_states = len(tr.states)
        with running_daemon(cfg, tmp_path / "daemon2.log") as d2:
            assert wait_until(lambda: c.daemon_alive(0.5), DAEMON_UP_GUARD_S), d2.output()[-2000:]
            assert tr.wait_for(lambda t: "SWAP" in t.states[n_states:], 60), (
                tr.states[n_states:], d2.output()[-3000:])
            assert "RECOVERING" in tr.states[n_states:]
            st = c.status()
            assert st["state"] == "SWAP" and st["mission_id"] == mid
            assert st["recovery"]["next_sortie"] == 2
            assert st["recovery"]["mission_clock_s"] == pytest.approx(rec["mission_clock_s"])
            r = c.command("start")
            assert not r.ok and r.state == "SWAP", r
            r = c.command("next_sortie", {"reason": "batteries swapped"})
            assert r.ok and r.state == "PREFLIGHT", r
            assert tr.wait_state("LANDED", 150), (tr.states[n_states:], d2.output()[-3000:])

    rows = _captures(mdir)
    assert [r["index"] for r in rows] == list(range(len(rows)))  # one numbering
    assert rows[:len(rows1)] == rows1 and len(rows) > len(rows1)
    later = rows[len(rows1):]
    assert min(r["mission_time_s"] for r in later) >= rec["mission_clock_s"]
    assert all(abs(r["mission_time_s"] - r["planned_time_s"]) < 0.5 for r in later)
    summary = json.loads((mdir / "summary.json").read_text())
    assert summary["outcome"] == "landed" and summary["run"] == 2 and summary["recovered"]
    assert [f["sortie"] for f in summary["sorties"]] == [1, 2]
    assert summary["captures_taken"] == len(rows) == summary["captures_planned"]
    kinds = [json.loads(line)["kind"] for line in
             (mdir / "events.jsonl").read_text().splitlines()
             if json.loads(line).get("run") == 2]
    assert "swap_resumed" in kinds and "sortie_start" in kinds and "landed" in kinds
