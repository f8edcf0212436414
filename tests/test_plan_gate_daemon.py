"""The daemon's ``start`` runs the same gate as ``fly`` (issue 10, part 1): the real daemon in
its own process, real zenoh on loopback, plans from a planning worker in the daemon's worker
process (tests/gate_helpers.bad_plan_worker). Each unflyable plan is refused with the reason in
the reply, the state stays PLANNED and no mission directory is made; the status shows the safety
numbers in force and the plan's own; an incomplete plan starts only with an explicit
``{"accept_incomplete": true}``.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from daemon_helpers import daemon_config, free_tcp_port, free_udp_base
from daemon_waits import wait_daemon_up
from process_helpers import running_daemon

from daemon.ground import DaemonClient, StatusTracker

pytestmark = [pytest.mark.timeout(600)]  # a hang guard (busy machines)


def test_daemon_start_refuses_unflyable_plans(tmp_path: Path) -> None:
    zport, ubase = free_tcp_port(), free_udp_base(3)
    cfg = daemon_config(tmp_path, zport, ubase, worker="gate_helpers:bad_plan_worker",
                        flight={"connect_timeout_s": 30.0})
    missions = tmp_path / "missions"
    with running_daemon(cfg, tmp_path / "daemon.log") as d, \
            DaemonClient("test", [f"tcp/127.0.0.1:{zport}"]).open() as c:
        tr = StatusTracker(c).start()
        wait_daemon_up(tr, d)
        st = c.status()
        assert st is not None and st["safety"] == {
            "d_safe_m": 5.0, "d_clear_m": 3.0, "separation_margin_m": 2.0,
            "planned_separation_m": 8.0, "source": "built-in defaults"}
        # the plan command cannot lower the safety numbers either
        r = c.command("plan", {"params": {"safety": {"d_safe_m": 2.0}}})
        assert not r.ok and "below the config's 5" in (r.error or ""), r
        r = c.command("plan", {"params": {"limits": {"v_xy_mps": 8.0}}})
        assert not r.ok and "v_xy_mps 8 is above the config's 5" in (r.error or ""), r
        def plan_of(t: StatusTracker) -> dict:
            st = t.latest or {}
            return (st.get("plan") or {}) if st.get("state") == "PLANNED" else {}

        for seed, needle in ((1, "uav1 and uav2 come 1.00 m apart"),
                             (3, "planned with d_safe_m = 3 m, below the config's 5 m"),
                             (2, "INCOMPLETE: coverage 44.0% of the 92% target")):
            r = c.command("plan", {"seed": seed})
            assert r.ok, r
            rid = r.data["request_id"]
            assert tr.wait_for(lambda t, rid=rid: rid in str(plan_of(t).get("path")), 60), tr.states
            r = c.command("start", timeout_s=60.0)
            assert not r.ok and r.state == "PLANNED", r
            assert "plan refused" in (r.error or "") and needle in (r.error or ""), r.error
            assert tr.wait_for(lambda t: "check" in plan_of(t), 10)
            plan = plan_of(tr)
            assert plan["check"]["ok"] is False and plan["check"]["reasons"]
        assert plan["completion"]["complete"] is False
        assert plan["planned_safety"] == {"d_safe_m": 5.0, "d_clear_m": 3.0}
        assert sorted(p.name for p in missions.iterdir()) == ["plans"]  # no mission directory
        # a truthy non-boolean is not an explicit acceptance
        r = c.command("start", {"accept_incomplete": 1})
        assert not r.ok and "accept_incomplete" in (r.error or ""), r
        r = c.command("start", {"accept_incomplete": True}, timeout_s=60.0)
        assert r.ok and r.state == "PREFLIGHT", r  # through the gate: connecting (no vehicle)
        r = c.command("abort")
        assert r.ok, r
        assert tr.wait_for(lambda t: (t.latest or {}).get("state") == "ABORTED", 30), tr.states
