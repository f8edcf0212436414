"""The command flood of bench/bench_daemon.py (``--flood``, ``--flood-only``; the figures and
targets are in its docstring): a second flight flooded from another process with invalid or
out-of-state commands from rotating client ids, an operator ``abort`` in the middle, the daemon's
event-loop lag beside the bare-timer floor (bench/bench_timer.py) measured at the same time.

``run_flood`` measures, ``print_flood`` prints and says whether the targets were met; ``pct`` is
the percentile (numpy's, interpolated) of every figure of the daemon bench.
"""

from __future__ import annotations

import json
import threading
import time
from typing import Any

import numpy as np
from bench_timer import timer_child
from daemon_waits import queryable_matched

from daemon.ground import DaemonClient, StatusTracker

FLOOD_S = 2.0
BASELINE_S = 2.5  # flight without the flood just before it, for the load's own loop lag
LAG_WINDOW_S = 0.25  # the status period (4 Hz): loop_lag_max_ms is the max over one window
SAFETY_PAUSES = ("link_lost", "deadman", "gps_lost", "left_offboard", "separation_violation",
                 "separation_warning", "fence_breach", "battery_low")



def pct(xs: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(xs), q)) if xs else float("nan")


def flood_payloads() -> list[tuple[str, bytes]]:
    """Invalid or out-of-state commands (none may change anything while flying)."""
    nested = b'{"params": ' + b"[" * 30000 + b"]" * 30000 + b"}"
    junk_field = b'{"junk": "' + b"x" * 60000 + b'"}'
    return [("plan", nested), ("plan", b'{"n_uavs": true}'), ("start", b"{oops"),
            ("start", b"{}"), ("resume", b'{"pause_id": 0}'), ("fly_to_moon", b"{}"),
            ("plan", junk_field), ("pause", b'{"reason": 5}'), ("start", b"x" * 5000)]


def flood_process(port: int, n: int, seconds: float, out: Any, go: Any) -> None:
    """Runs in its own process (spawn): n commands at an even pace over ``seconds``, rotating
    client ids; records how each was answered."""
    kinds: dict[str, int] = {}
    t_last = [0.0]
    lock = threading.Lock()
    done = threading.Event()
    payloads = flood_payloads()

    def on_reply(r: Any) -> None:
        sample = r.ok if r.ok is not None else r.err
        try:
            body = json.loads(sample.payload.to_bytes())
            kind = (body.get("data") or {}).get("refused") or ("ok" if body.get("ok") else
                                                               "refused in the loop")
        except (ValueError, AttributeError):
            kind = "no daemon reply"
        with lock:
            kinds[kind] = kinds.get(kind, 0) + 1
            t_last[0] = time.monotonic()
            if sum(kinds.values()) == n:
                done.set()

    with DaemonClient("test", [f"tcp/127.0.0.1:{port}"]) as c, \
            queryable_matched(c.session, c.keys.cmd("start")) as matched:
        # the daemon's command queryable is reachable (zenoh's matching event)
        assert matched.wait(10)
        out.put("ready")
        assert go.get(timeout=60) == "go"
        t0 = time.monotonic()
        for i in range(n):
            delay = t0 + i * seconds / n - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            verb, body = payloads[i % len(payloads)]
            c.session.get(c.keys.cmd(verb), on_reply, payload=body, timeout=30.0,
                          attachment=f"flood-{i % 97}".encode())
        t_sent = time.monotonic() - t0
        done.wait(40)
        with lock:
            out.put((dict(kinds), t_sent, t_last[0] - t0))


def window_maxima(samples: list[float], rate_hz: float, window_s: float) -> list[float]:
    k = max(1, round(rate_hz * window_s))
    return [max(samples[i:i + k]) for i in range(0, len(samples), k)]


def run_flood(c: DaemonClient, tr: StatusTracker, ctx: Any, port: int,
              n: int) -> dict[str, Any]:
    """Plan, fly, flood with an abort in the middle (see the module docstring)."""
    n_states = len(tr.states)
    r = c.command("plan", {"params": {"search": {"max_rounds": 1}}})
    assert r.ok, r
    assert tr.wait_for(lambda t: "PLANNED" in t.states[n_states:], 60), tr.states
    r = c.command("start")
    assert r.ok, r
    assert tr.wait_for(lambda t: "EXECUTING" in t.states[n_states:], 120), tr.states
    q_out, q_go = ctx.Queue(), ctx.Queue()
    flooder = ctx.Process(target=flood_process, args=(port, n, FLOOD_S, q_out, q_go))
    flooder.start()
    assert q_out.get(timeout=30) == "ready"
    parent, child = ctx.Pipe()
    timer = ctx.Process(target=timer_child, args=(100.0, 60.0, child))
    timer.start()
    lags: list[tuple[float, float]] = []
    c.subscribe_status(lambda st: lags.append((time.monotonic(),
                                                float(st.get("loop_lag_max_ms") or 0.0))))
    n_events = len(tr.events)
    t_base = time.monotonic()
    time.sleep(BASELINE_S)  # the same flight without the flood: the load's own share
    t0 = time.monotonic()
    q_go.put("go")
    time.sleep(FLOOD_S / 2)
    abort = c.command("abort", {"reason": "bench: abort during the flood"}, timeout_s=5.0)
    time.sleep(max(0.0, t0 + FLOOD_S + 0.5 - time.monotonic()))
    t1 = time.monotonic()
    parent.send("stop")
    floor = parent.recv()
    timer.join(10)
    kinds, t_sent, t_drain = q_out.get(timeout=60)
    flooder.join(10)
    burst_lags = [lag for t, lag in lags if t0 <= t <= t1]
    base_lags = [lag for t, lag in lags if t_base <= t < t0]
    events = tr.events[n_events:]
    pauses = [e for e in events if e.get("kind") in SAFETY_PAUSES]
    floor_max = window_maxima(floor, 100.0, LAG_WINDOW_S)
    down = tr.wait_for(lambda t: bool({"ABORTED", "LANDED", "FAILED"} & set(t.states[n_states:])),
                       300)
    return {"down": down, "states": tr.states[n_states:], "kinds": kinds, "t_sent": t_sent,
            "t_drain": t_drain, "abort": abort,
            "lag_p99": pct(burst_lags, 99), "lag_max": max(burst_lags, default=float("nan")),
            "base_p99": pct(base_lags, 99), "base_max": max(base_lags, default=float("nan")),
            "n_lag": len(burst_lags), "floor_p99": 1000 * pct(floor_max, 99),
            "floor_max": 1000 * max(floor_max, default=float("nan")),
            "pauses": [(e["kind"], e["message"]) for e in pauses]}


def print_flood(flood: dict[str, Any], n: int) -> bool:
    ab = flood["abort"]
    kinds = ", ".join(f"{k} {v}" for k, v in sorted(flood["kinds"].items()))
    print(f"  command flood: {n} commands sent in {flood['t_sent']:.2f} s from 97 client ids; "
          f"answered: {kinds}; last answer {flood['t_drain']:.2f} s after the first send")
    print(f"  flood: daemon loop lag p99 {flood['lag_p99']:.1f} ms, max {flood['lag_max']:.1f} ms "
          f"({flood['n_lag']} windows of 250 ms; target p99 <= 50 ms); bare-timer floor at the "
          f"same time p99 {flood['floor_p99']:.1f} ms, max {flood['floor_max']:.1f} ms; ratio "
          f"p99 {flood['lag_p99'] / max(flood['floor_p99'], 0.1):.1f}x, max "
          f"{flood['lag_max'] / max(flood['floor_max'], 0.1):.1f}x")
    print(f"  flood: the same flight in the {BASELINE_S:g} s before the burst: loop lag p99 "
          f"{flood['base_p99']:.1f} ms, max {flood['base_max']:.1f} ms (burst/before p99 "
          f"{flood['lag_p99'] / max(flood['base_p99'], 0.1):.1f}x)")
    print(f"  flood: abort round trip {1000 * ab.rtt_s:.1f} ms, ok={ab.ok}, state {ab.state} "
          "(target <= 200 ms)")
    print(f"  flood: safety pauses during the burst: {len(flood['pauses'])} "
          f"{flood['pauses'][:3]} (target: none); states after: {flood['states']}")
    return (flood["lag_p99"] <= 50.0 and ab.ok and ab.state == "RETURNING"
            and ab.rtt_s <= 0.200 and not flood["pauses"] and sum(flood["kinds"].values()) == n)
