"""Daemon benchmark: three simulated vehicles flying, the daemon in its own process, this process
a zenoh client.

Measures and prints:
- telemetry latency to a subscriber in another process (a spawned one: this process also runs
  the simulated vehicles), p50/p99/max, two ways:
  from the sample's arrival at the daemon (``t_sample_unix``: MAVSDK position callback) and from
  the daemon's publish (``t_daemon_unix``); same machine, same clock. Target: arrival p99 <= 50 ms;
- command round trip (client get -> daemon validates, checks the state, replies): p50/p99/max for
  rejected commands (out of state: refused on arrival by daemon.service.command_gate, nothing
  changes)
  and real pause/resume (through the event loop). Target: p99 < 100 ms;
- liveliness: time from SIGKILL of the daemon to the DELETE of its token at the client (the
  kernel closes the dead process's TCP socket, so this is immediate), and for a frozen daemon
  (SIGSTOP: sockets stay open) where only ``zenoh.lease_ms`` 2000 (the default config) detects
  it. Target: < 3 s;
- the daemon process's CPU use while flying;
- a command flood during a second flight: ``--flood`` commands (default 1000) in 2 s from
  another process, every one invalid or out of state, from rotating client ids (so the per-client
  rate limit alone does not save the daemon), with an operator ``abort`` in the middle. Reported:
  the daemon's event-loop lag (p99 of the 250 ms status maxima during the burst, target
  <= 50 ms) beside the bare-timer floor measured at the same time in another process
  (bench/bench_timer.py, 100 Hz like the telemetry poll, the same 250 ms maxima) and their
  ratio, and beside the same flight's loop lag in the 2.5 s before the burst (what the load
  alone does to this process: the bare timer needs no CPU, the daemon does); the abort's round
  trip (target <= 200 ms, state RETURNING in its reply); link-loss and
  other safety-pause events during the burst (target: none); how each flood command was
  answered and when the last answer came.

    .venv/bin/python bench/bench_daemon.py [--seconds 20] [--commands 100] [--kills 3]
        [--flood 1000]
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO), str(REPO / "tests"), str(REPO / "bench")]

from bench_timer import timer_child  # noqa: E402
from daemon_helpers import (  # noqa: E402
    DaemonProcess,
    daemon_config,
    free_tcp_port,
    free_udp_base,
    sim_fleet,
    wait_until,
)

from daemon.ground import DaemonClient, StatusTracker  # noqa: E402

FLOOD_S = 2.0
BASELINE_S = 2.5  # flight without the flood just before it, for the load's own loop lag
LAG_WINDOW_S = 0.25  # the status period (4 Hz): loop_lag_max_ms is the max over one window
SAFETY_PAUSES = ("link_lost", "deadman", "gps_lost", "left_offboard", "separation_violation",
                 "separation_warning", "fence_breach", "battery_low")


def pct(xs: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(xs), q)) if xs else float("nan")


def fmt_ms(xs: list[float]) -> str:
    ms = [1000 * x for x in xs]
    return (f"n={len(ms)} p50={pct(ms, 50):.2f} ms  p99={pct(ms, 99):.2f} ms  "
            f"max={max(ms) if ms else float('nan'):.2f} ms")


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def subscriber_process(port: int, seconds: float, out: Any) -> None:
    """Runs in its own process (spawn): subscribe to telemetry, record latencies."""
    lat_arrival: list[float] = []
    lat_publish: list[float] = []
    seen: dict[str, float] = {}
    stamps: dict[str, list[float]] = {}  # t_daemon_unix of every sample, per vehicle
    repeats = [0]
    lock = threading.Lock()

    def on_tm(vid: str, tm: dict) -> None:
        now = time.time()
        if not tm.get("in_air"):
            return
        with lock:
            stamps.setdefault(vid, []).append(float(tm["t_daemon_unix"]))
            lat_publish.append(now - float(tm["t_daemon_unix"]))
            ts = tm.get("t_sample_unix")
            if ts is None:
                return
            # first delivery of each position sample only: a vehicle whose samples stall is
            # re-published with its last sample (1.5 periods), that is not new telemetry
            if ts - seen.get(vid, 0.0) > 0.002:
                seen[vid] = ts
                lat_arrival.append(now - float(ts))
            else:
                repeats[0] += 1

    with DaemonClient("test", [f"tcp/127.0.0.1:{port}"]) as c:
        c.subscribe_telemetry(on_tm)
        out.put("ready")
        time.sleep(seconds)
    with lock:
        rates = {vid: (len(ts) - 1) / (ts[-1] - ts[0]) for vid, ts in stamps.items()
                 if len(ts) > 1 and ts[-1] > ts[0]}
        out.put((lat_arrival, lat_publish, repeats[0], rates))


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

    with DaemonClient("test", [f"tcp/127.0.0.1:{port}"]) as c:
        assert wait_until(lambda: c.connected_peers() > 0, 10)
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


def kill_and_time(d: DaemonProcess, tr: StatusTracker, sig: int = signal.SIGKILL) -> float:
    n0 = len(tr.liveliness)
    d.signal(sig)
    t_kill = time.monotonic()
    if sig == signal.SIGKILL:
        d.wait(10)
    ok = tr.wait_for(lambda t: any(k.endswith("alive/daemon") and not alive
                                   for _, k, alive in t.liveliness[n0:]), 15)
    if not ok:
        return float("inf")
    t_gone = next(ts for ts, k, alive in tr.liveliness[n0:]
                  if k.endswith("alive/daemon") and not alive)
    if sig != signal.SIGKILL:
        d.signal(signal.SIGKILL)
        d.signal(signal.SIGCONT)
        d.wait(10)
    return t_gone - t_kill


def run_flight(c: DaemonClient, tr: StatusTracker, d: DaemonProcess, ctx: Any, port: int,
               seconds: float, n_commands: int) -> dict[str, Any]:
    """The first flight: telemetry latency, command round trips, loop lag, CPU."""
    out = ctx.Queue()
    r = c.command("plan", {"params": {"search": {"max_rounds": 1}}})
    assert r.ok, r
    assert tr.wait_state("PLANNED", 60)
    assert c.command("start").ok
    assert tr.wait_state("EXECUTING", 120), tr.states
    sub = ctx.Process(target=subscriber_process, args=(port, seconds, out))
    sub.start()
    assert out.get(timeout=30) == "ready"
    assert d.proc is not None
    lags: list[float] = []
    c.subscribe_status(lambda st: lags.append(float(st.get("loop_lag_max_ms") or 0.0)))
    cpu0, t0 = cpu_s(d.proc.pid), time.monotonic()
    rtt_reject: list[float] = []
    for _ in range(n_commands):  # paced under the per-client rate limit (10/s)
        rr = c.command("start", timeout_s=2.0)
        # refused on arrival for the state (never rate limited: paced under the limit)
        assert rr.replied and not rr.ok and rr.data.get("refused") == "state", rr
        rtt_reject.append(rr.rtt_s)
        time.sleep(0.11)
    rtt_real: list[float] = []
    for _ in range(3):
        for verb in ("pause", "resume"):
            rr = c.command("pause", timeout_s=2.0) if verb == "pause" else \
                c.resume(timeout_s=2.0)
            if rr.ok:
                rtt_real.append(rr.rtt_s)
            time.sleep(0.5)
    remaining = seconds - (time.monotonic() - t0)
    if remaining > 0:
        time.sleep(remaining)
    cpu = (cpu_s(d.proc.pid) - cpu0) / (time.monotonic() - t0)
    lag_window = list(lags)
    t_late = time.monotonic()  # a late client's first status: a query the daemon answers
    with DaemonClient("test", [f"tcp/127.0.0.1:{port}"]) as late:
        late_status = late.status(5.0)
    late_s = time.monotonic() - t_late if late_status is not None else math.inf
    lat_arrival, lat_publish, repeats, rates = out.get(timeout=60)
    sub.join(10)
    state = (c.status() or {}).get("state")
    if state in ("EXECUTING", "PAUSED"):  # home on the return legs: the next preflight
        c.command("return")                # checks the launch points
    assert tr.wait_for(lambda t: t.latest is not None and t.latest["state"] in (
        "LANDED", "ABORTED", "FAILED"), 180), tr.states
    return {"lat_arrival": lat_arrival, "lat_publish": lat_publish, "repeats": repeats,
            "rtt_reject": rtt_reject, "rtt_real": rtt_real, "lags": lag_window, "cpu": cpu,
            "state": state, "telemetry_rate_hz": rates, "late_status_s": late_s}


def run_kills(c: DaemonClient, tr: StatusTracker, d: DaemonProcess, cfg: Path, tmp: Path,
              n: int) -> tuple[list[float], float]:
    kills = [kill_and_time(d, tr)]
    for k in range(1, n):
        d = DaemonProcess(cfg, tmp / f"daemon-{k}.log").start()
        assert wait_until(lambda: c.daemon_alive(0.5), 30)
        time.sleep(1.0)
        kills.append(kill_and_time(d, tr))
    # a frozen daemon (SIGSTOP: its sockets stay open) is only detected by the lease
    d = DaemonProcess(cfg, tmp / "daemon-frozen.log").start()
    assert wait_until(lambda: c.daemon_alive(0.5), 30)
    time.sleep(1.0)
    return kills, kill_and_time(d, tr, signal.SIGSTOP)


def print_flight(f: dict[str, Any], kills: list[float], frozen: float) -> bool:
    lags = f["lags"]
    print(f"  telemetry arrival -> subscriber: {fmt_ms(f['lat_arrival'])}   (target p99 <= "
          "50 ms)")
    print(f"  telemetry publish -> subscriber: {fmt_ms(f['lat_publish'])}   ({f['repeats']} "
          "re-sends of a stalled vehicle's last sample not counted above)")
    rates = ", ".join(f"{vid} {hz:.1f} Hz" for vid, hz in sorted(f["telemetry_rate_hz"].items()))
    print(f"  telemetry rate at the subscriber: {rates}   (10 Hz published; was asserted > 8 Hz "
          "in tests/test_daemon_e2e.py)")
    print(f"  a late client's first status (open, query, answer): {f['late_status_s']:.2f} s   "
          "(was asserted < 3 s in tests/test_daemon_e2e.py)")
    print(f"  command round trip, rejected:   {fmt_ms(f['rtt_reject'])}   (target p99 < 100 ms)")
    print(f"  command round trip, pause/resume: {fmt_ms(f['rtt_real'])}")
    print("  liveliness loss after SIGKILL: " + ", ".join(f"{k:.2f} s" for k in kills)
          + f"   (max {max(kills):.2f} s, target < 3 s; lease 2000 ms)")
    print(f"  liveliness loss of a frozen daemon (SIGSTOP, lease expiry): {frozen:.2f} s")
    print(f"  daemon event-loop lag (max per 250 ms status): p50={pct(lags, 50):.1f} ms "
          f"p99={pct(lags, 99):.1f} ms max={max(lags, default=0):.1f} ms")
    print(f"  daemon CPU while flying: {100 * f['cpu']:.1f} % of one core (state at end: "
          f"{f['state']})")
    return (pct(f["lat_arrival"], 99) <= 0.050 and pct(f["rtt_reject"], 99) < 0.100
            and max([*kills, frozen]) < 3.0)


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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="telemetry sampling window")
    ap.add_argument("--commands", type=int, default=100)
    ap.add_argument("--flood", type=int, default=1000, help="commands in the 2 s burst (0: none)")
    ap.add_argument("--flood-only", action="store_true", help="only the command flood")
    ap.add_argument("--kills", type=int, default=3)
    args = ap.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="bench-daemon-"))
    zport, ubase = free_tcp_port(), free_udp_base(3)
    cfg = daemon_config(tmp, zport, ubase, n=3)
    ctx = mp.get_context("spawn")
    flight: dict[str, Any] | None = None
    flood: dict[str, Any] | None = None
    with sim_fleet(3, ubase) as _sim, \
            DaemonClient("test", [f"tcp/127.0.0.1:{zport}"]) as c:
        d = DaemonProcess(cfg, tmp / "daemon-0.log").start()
        tr = StatusTracker(c).start()
        try:
            assert wait_until(lambda: c.daemon_alive(0.5), 120), "daemon did not start"
            assert tr.wait_for(lambda t: t.latest is not None, 10)
            if not args.flood_only:
                flight = run_flight(c, tr, d, ctx, zport, args.seconds, args.commands)
            if args.flood:
                flood = run_flood(c, tr, ctx, zport, args.flood)
            if not args.flood_only:
                kills, frozen = run_kills(c, tr, d, cfg, tmp, args.kills)
        finally:
            d.stop()

    print("reconfleet daemon benchmark (3 simulated vehicles, loopback, "
          f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.2f})")
    ok = print_flight(flight, kills, frozen) if flight is not None else True
    if flood is not None:
        ok = print_flood(flood, args.flood) and ok
    shutil.rmtree(tmp, ignore_errors=True)
    print("  targets met" if ok else "  TARGETS NOT MET")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
