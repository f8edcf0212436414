"""The command admission gate (daemon.service.command_gate) on virtual clocks: bounded priority
queue,
busy replies, per-client and total rate limits, expiry on arrival and while queued, cheap strict
validation. The same rules against the real daemon: tests/test_daemon_flood.py."""

from __future__ import annotations

import json

import pytest

from daemon.config import CommandLimits
from daemon.service import BUSY, EXPIRED, INVALID, RATE, STATE, CommandGate, Ticket, client_id_of

ANY = "ANY"  # a state the command table does not know: the gate's state pre-check lets all pass


class Clocks:
    def __init__(self) -> None:
        self.mono, self.wall = 100.0, 1_800_000_000.0

    def step(self, dt_s: float) -> None:
        self.mono += dt_s
        self.wall += dt_s


def gate(**kw: object) -> tuple[CommandGate, Clocks]:
    clk = Clocks()
    return CommandGate(CommandLimits.model_validate(kw), lambda: clk.mono,
                       lambda: clk.wall), clk


def ticket(verb: str, body: object = None, client: str = "c1") -> Ticket:
    raw = body if isinstance(body, bytes) else json.dumps(body or {}).encode()
    return Ticket(None, verb, raw, 0.0, True, client)


def test_full_queue_says_busy_and_safety_verbs_displace_the_rest() -> None:
    g, _ = gate(queue_max=3, rate_hz=100, burst=100, total_rate_hz=100)
    for k in range(3):
        assert g.admit(ticket("start", client=f"c{k}"), ANY) == []
    late = ticket("plan")
    (r,) = g.admit(late, ANY)
    assert r.ticket is late and r.kind == BUSY and "busy" in r.reason
    abort = ticket("abort")
    (r,) = g.admit(abort, ANY)  # displaces the newest lowest-priority one
    assert r.kind == BUSY and r.ticket.verb == "start" and r.ticket is not abort
    (r,) = g.admit(ticket("pause"), ANY)
    assert r.ticket.verb == "start"
    land = ticket("land")
    (r,) = g.admit(land, ANY)
    assert r.ticket.verb == "start"
    (r,) = g.admit(ticket("pause"), ANY)  # lowest queued is a pause: no displacing
    assert r.kind == BUSY and r.ticket.verb == "pause"
    popped = [g.pop() for _ in range(3)]
    assert [t.verb for t in popped if t is not None] == ["abort", "land", "pause"]
    assert g.pop() is None
    assert g.refused[BUSY] == 5


def test_priority_order_then_arrival_order() -> None:
    g, _ = gate(rate_hz=100, burst=100, total_rate_hz=100)
    verbs = ["start", "resume", "pause", "return", "land", "abort", "plan"]
    for v in verbs:
        body = {"pause_id": 1} if v == "resume" else {}
        assert g.admit(ticket(v, body), ANY) == []
    order = []
    while (t := g.pop()) is not None:
        order.append(t.verb)
    assert order == ["abort", "land", "return", "pause", "start", "resume", "plan"]


def test_per_client_rate_limit_spares_safety_verbs_and_other_clients() -> None:
    g, clk = gate(rate_hz=2, burst=3, total_rate_hz=1000)
    kinds = [g.admit(ticket("start"), ANY) for _ in range(5)]
    assert [k[0].kind if k else None for k in kinds] == [None, None, None, RATE, RATE]
    assert "rate limited" in kinds[3][0].reason
    assert g.admit(ticket("abort"), ANY) == []  # never rate limited
    assert g.admit(ticket("start", client="c2"), ANY) == []
    clk.step(0.5)  # one token back at 2/s
    assert g.admit(ticket("start"), ANY) == []
    assert g.admit(ticket("start"), ANY)[0].kind == RATE
    # junk costs a token too: a client cannot hammer validation
    g2, _ = gate(rate_hz=1, burst=2, total_rate_hz=1000)
    assert g2.admit(ticket("plan", b"{oops"), "IDLE")[0].kind == INVALID
    assert g2.admit(ticket("plan", b"{oops"), "IDLE")[0].kind == INVALID
    assert g2.admit(ticket("plan", b"{oops"), "IDLE")[0].kind == RATE


def test_total_rate_limit_holds_against_changing_client_ids() -> None:
    g, _ = gate(rate_hz=100, burst=100, total_rate_hz=5, queue_max=100)
    out = [g.admit(ticket("start", client=f"id{k}"), ANY) for k in range(8)]
    assert sum(1 for r in out if not r) == 5
    assert all(r[0].kind == RATE and "all clients" in r[0].reason for r in out if r)
    assert g.admit(ticket("land", client="id99"), ANY) == []


def test_expiry_on_arrival_and_while_queued() -> None:
    g, clk = gate(ttl_s=3.0, max_ttl_s=30.0)
    (r,) = g.admit(ticket("start", {"expires_unix": clk.wall - 0.5}), "PLANNED")
    assert r.kind == EXPIRED and "in the past" in r.reason
    (r,) = g.admit(ticket("start", {"expires_unix": clk.wall + 3600}), "PLANNED")
    assert r.kind == EXPIRED and "ahead" in r.reason
    named = ticket("start", {"expires_unix": clk.wall + 1.0})
    default = ticket("plan", {})
    assert g.admit(named, "PLANNED") == [] and g.admit(default, "PLANNED") == []
    clk.step(1.5)  # past the named expiry, within the default ttl
    assert g.pop() is named and "expired" in (g.stale(named) or "")
    assert g.pop() is default and g.stale(default) is None
    clk.step(2.0)
    assert "waited 3.5 s" in (g.stale(default) or "")
    assert g.refused[EXPIRED] == 4 and g.take_unreported()[EXPIRED] == 4
    assert g.take_unreported() == {}


@pytest.mark.parametrize(("verb", "body", "needle"), [
    ("plan", b'{"params": ' + b"[" * 30000 + b"]" * 30000 + b"}", "more than 256 arrays"),
    ("plan", b'{"params": ' + b'{"a": ' * 19 + b"1" + b"}" * 20, "nested deeper"),
    ("plan", b'{"n_uavs": true}', "n_uavs"),
    ("plan", b'{"n_uavs": "3"}', "n_uavs"),
    ("resume", b'{"pause_id": true}', "pause_id"),
    ("start", b'{"expires_unix": "soon"}', "expires_unix"),
    ("start", b"x" * 5000, "larger than 4096"),
    ("cmd/*", b"{}", "unknown command"),
])
def test_invalid_commands_are_refused_with_the_reason(verb: str, body: bytes,
                                                      needle: str) -> None:
    g, _ = gate()
    (r,) = g.admit(ticket(verb, body), "IDLE")
    assert r.kind == INVALID and needle in r.reason, r.reason
    assert g.queued() == 0


def test_commands_that_cannot_fit_the_state_never_reach_the_loop() -> None:
    g, _ = gate()
    (r,) = g.admit(ticket("start"), "EXECUTING")
    assert r.kind == STATE and "state EXECUTING" in r.reason
    (r,) = g.admit(ticket("resume", {"pause_id": 0}), "EXECUTING")
    assert r.kind == STATE and "can only resume" in r.reason
    (r,) = g.admit(ticket("plan", b"{oops"), "EXECUTING")  # malformed says so first
    assert r.kind == INVALID
    assert g.admit(ticket("abort"), "EXECUTING") == [] and g.queued() == 1


def test_client_id_from_the_attachment() -> None:
    assert client_id_of(b"abc123") == "abc123"
    assert client_id_of(None) == client_id_of(b"") == client_id_of(b"x" * 65) == "anonymous"
    assert client_id_of(b"\x00\x01") == "anonymous"
