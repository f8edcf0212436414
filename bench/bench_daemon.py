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
  answered and when the last answer came (bench/daemon_flood.py).

    .venv/bin/python bench/bench_daemon.py [--seconds 20] [--commands 100] [--kills 3]
        [--flood 1000]
"""

from __future__ import annotations

import argparse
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

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO), str(REPO / "tests"), str(REPO / "bench")]

from daemon_flood import pct, print_flood, run_flood  # noqa: E402
from daemon_helpers import daemon_config, free_tcp_port, free_udp_base, sim_fleet  # noqa: E402
from daemon_waits import wait_daemon_up  # noqa: E402
from process_helpers import DaemonProcess  # noqa: E402

from daemon.ground import DaemonClient, StatusTracker  # noqa: E402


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
        wait_daemon_up(tr, d)  # its token, status queryable and first status
        kills.append(kill_and_time(d, tr))
    # a frozen daemon (SIGSTOP: its sockets stay open) is only detected by the lease
    d = DaemonProcess(cfg, tmp / "daemon-frozen.log").start()
    wait_daemon_up(tr, d)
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
            wait_daemon_up(tr, d)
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
