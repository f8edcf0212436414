"""The ground side's order of the state (daemon.ground.status_tracker): statuses and ``state``
events travel on different keys and arrive in either order; the tracker orders them by the
daemon's ``state_seq`` and never goes back to an older state.

A real zenoh session plays the daemon (it answers ``status`` naming itself, so a real client
admits its samples) and publishes, out of order as a loaded daemon does, what the daemon builds
(daemon.wire.payloads). The daemon's side of the numbering (one per change, on the status and
on every event): tests/test_vt_daemon_flight.py.
"""

from __future__ import annotations

from typing import Any

import zenoh
from daemon_helpers import free_tcp_port
from daemon_waits import status_once_matched

from daemon.config import ZenohConfig
from daemon.ground import DaemonClient, StateOrder, StatusTracker
from daemon.wire import KeySpace, dumps, payloads, session_config

FLEET = "order"
#: a hang guard on a zenoh round trip on loopback, not a figure
ARRIVAL_GUARD_S = 10.0


def _status(zid: str, seq: int, state: str, state_seq: int) -> dict[str, Any]:
    st = payloads.build_status(
        fleet_id=FLEET, zid=zid, seq=seq, state=state, since_unix=1.0, reason="", aborting=False,
        snapshot=None, vehicle_ids=["uav1"], mission_id=None, plan=None, planning=None,
        unfinished=[], last_error=None, d_safe_m=5.0, state_seq=state_seq)
    return {**st.wire(), "daemon_zid": zid}


def _state_event(zid: str, seq: int, before: str, after: str, state_seq: int) -> dict[str, Any]:
    ev = payloads.build_event(seq, "state", f"{before} -> {after}", state=after,
                              state_seq=state_seq, data={"from": before, "to": after})
    return {**ev.wire(), "daemon_zid": zid}


def test_states_never_go_back_when_status_and_events_arrive_out_of_order() -> None:
    port = free_tcp_port()
    keys = KeySpace(FLEET)
    fake = zenoh.open(session_config(ZenohConfig(listen=[f"tcp/127.0.0.1:{port}"], connect=[])))
    zid = str(fake.zid())
    current = {"status": _status(zid, 1, "PREFLIGHT", 3)}
    queryable = fake.declare_queryable(
        keys.status, lambda q: (q.reply(keys.status, dumps(current["status"])), q.drop()))
    try:
        with DaemonClient(FLEET, connect=[f"tcp/127.0.0.1:{port}"]) as c:
            # the client's session reaches the fake daemon's queryable: then one query
            assert status_once_matched(c, ARRIVAL_GUARD_S) is not None
            assert c.daemon_zid == zid
            tr = StatusTracker(c).start()
            assert tr.wait_for(lambda t: t.states == ["PREFLIGHT"], ARRIVAL_GUARD_S), tr.states

            def status(seq: int, state: str, state_seq: int) -> None:
                """Publish a status and wait until the tracker has taken or refused it."""
                n = tr.stale
                fake.put(keys.status, dumps(_status(zid, seq, state, state_seq)))
                assert tr.wait_for(lambda t: (t.latest or {}).get("seq") == seq or t.stale > n,
                                   ARRIVAL_GUARD_S), (seq, state, tr.states)

            def event(seq: int, before: str, after: str, state_seq: int) -> None:
                n = len(tr.events)
                fake.put(keys.events, dumps(_state_event(zid, seq, before, after, state_seq)))
                assert tr.wait_for(lambda t: len(t.events) > n, ARRIVAL_GUARD_S), tr.events

            # the loaded daemon: each status is put at once, the events follow from their queue
            status(2, "TAKEOFF", 4)
            status(3, "EXECUTING", 5)
            event(10, "PREFLIGHT", "TAKEOFF", 4)  # late: TAKEOFF is older than EXECUTING
            event(11, "TAKEOFF", "EXECUTING", 5)
            assert tr.states == ["PREFLIGHT", "TAKEOFF", "EXECUTING"], tr.states
            assert tr.stale == 1
            # an event ahead of the status of its state, then a status overtaken on the way
            event(12, "EXECUTING", "PAUSED", 6)
            status(5, "PAUSED", 6)
            status(4, "EXECUTING", 5)  # older seq: refused, latest stays the PAUSED one
            assert (tr.latest or {}).get("state") == "PAUSED" and tr.stale == 2, tr.latest
            event(13, "PAUSED", "RETURNING", 7)
            status(6, "PAUSED", 6)  # a status built before the change, sent after its event
            assert tr.states == ["PREFLIGHT", "TAKEOFF", "EXECUTING", "PAUSED", "RETURNING"], \
                tr.states
            assert tr.stale == 3 and (tr.latest or {}).get("seq") == 5, (tr.stale, tr.latest)
            assert tr.wait_state("RETURNING", 0.0)
    finally:
        queryable.undeclare()
        fake.close()


def test_a_restarted_daemon_starts_a_new_order_and_the_old_one_is_stale() -> None:
    """``StateOrder`` on its own: numbers compare only within one daemon (``daemon_zid``); a
    restart starts again from 0, after which the replaced daemon's samples are stale; samples
    without a number (a daemon older than ``state_seq``) are taken in arrival order."""
    o = StateOrder()
    assert o.is_newer("z1", 0) and o.is_newer("z1", 4)
    assert o.is_newer("z1", 4) is None and o.is_newer("z1", 3) is False
    assert o.is_newer("z2", 0) is True  # the restarted daemon: its own order from 0
    assert o.is_newer("z2", 1) and o.is_newer("z1", 9) is False  # the replaced one is stale
    assert (o.zid, o.state_seq) == ("z2", 1)
    old = StateOrder()
    assert old.is_newer("z1", None) and old.is_newer("z1", None)  # arrival order
