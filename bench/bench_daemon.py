"""Daemon benchmark: three simulated vehicles flying, the daemon in its own process, this process
a zenoh client.

Measures and prints:
- telemetry latency to a subscriber in another process (a spawned one: this process also runs
  the simulated vehicles), p50/p99/max, two ways:
  from the sample's arrival at the daemon (``t_sample_unix``: MAVSDK position callback) and from
  the daemon's publish (``t_daemon_unix``); same machine, same clock. Target: arrival p99 <= 50 ms;
- command round trip (client get -> daemon validates, checks the state, replies): p50/p99/max for
  rejected commands (full path, nothing changes) and real pause/resume. Target: p99 < 100 ms;
- liveliness: time from SIGKILL of the daemon to the DELETE of its token at the client (the
  kernel closes the dead process's TCP socket, so this is immediate), and for a frozen daemon
  (SIGSTOP: sockets stay open) where only ``zenoh.lease_ms`` 2000 (the default config) detects
  it. Target: < 3 s;
- the daemon process's CPU use while flying.

    .venv/bin/python bench/bench_daemon.py [--seconds 20] [--commands 200] [--kills 3]
"""

from __future__ import annotations

import argparse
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
sys.path[:0] = [str(REPO), str(REPO / "tests")]

from daemon_helpers import (  # noqa: E402
    DaemonProcess,
    daemon_config,
    free_tcp_port,
    free_udp_base,
    sim_fleet,
    wait_until,
)

from daemon.client import DaemonClient, StatusTracker  # noqa: E402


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
    repeats = [0]
    lock = threading.Lock()

    def on_tm(vid: str, tm: dict) -> None:
        now = time.time()
        if not tm.get("in_air"):
            return
        with lock:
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
        out.put((lat_arrival, lat_publish, repeats[0]))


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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="telemetry sampling window")
    ap.add_argument("--commands", type=int, default=200)
    ap.add_argument("--kills", type=int, default=3)
    args = ap.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="bench-daemon-"))
    zport, ubase = free_tcp_port(), free_udp_base(3)
    cfg = daemon_config(tmp, zport, ubase, n=3)
    ctx = mp.get_context("spawn")
    out = ctx.Queue()
    with sim_fleet(3, ubase) as _sim, \
            DaemonClient("test", [f"tcp/127.0.0.1:{zport}"]) as c:
        d = DaemonProcess(cfg, tmp / "daemon-0.log").start()
        tr = StatusTracker(c).start()
        assert wait_until(lambda: c.daemon_alive(0.5), 30), "daemon did not start"
        assert tr.wait_for(lambda t: t.latest is not None, 10)
        # a longer quick plan: bigger square -> longer flight
        r = c.command("plan", {"params": {"search": {"max_rounds": 1}}})
        assert r.ok, r
        assert tr.wait_state("PLANNED", 60)
        assert c.command("start").ok
        assert tr.wait_state("EXECUTING", 120), tr.states
        sub = ctx.Process(target=subscriber_process, args=(zport, args.seconds, out))
        sub.start()
        assert out.get(timeout=30) == "ready"
        assert d.proc is not None
        lags: list[float] = []
        c.subscribe_status(lambda st: lags.append(float(st.get("loop_lag_max_ms") or 0.0)))
        cpu0, t0 = cpu_s(d.proc.pid), time.monotonic()
        rtt_reject: list[float] = []
        for _ in range(args.commands):
            rr = c.command("start", timeout_s=2.0)
            assert rr.replied and not rr.ok
            rtt_reject.append(rr.rtt_s)
            time.sleep(0.02)
        rtt_real: list[float] = []
        for _ in range(3):
            for verb in ("pause", "resume"):
                rr = c.command(verb, timeout_s=2.0)
                if rr.ok:
                    rtt_real.append(rr.rtt_s)
                time.sleep(0.5)
        remaining = args.seconds - (time.monotonic() - t0)
        if remaining > 0:
            time.sleep(remaining)
        cpu = (cpu_s(d.proc.pid) - cpu0) / (time.monotonic() - t0)
        lag_window = list(lags)
        lat_arrival, lat_publish, repeats = out.get(timeout=60)
        sub.join(10)
        state = c.status()["state"]
        kills = [kill_and_time(d, tr)]
        for k in range(1, args.kills):
            d = DaemonProcess(cfg, tmp / f"daemon-{k}.log").start()
            assert wait_until(lambda: c.daemon_alive(0.5), 30)
            time.sleep(1.0)
            kills.append(kill_and_time(d, tr))
        # a frozen daemon (SIGSTOP: its sockets stay open) is only detected by the lease
        d = DaemonProcess(cfg, tmp / "daemon-frozen.log").start()
        assert wait_until(lambda: c.daemon_alive(0.5), 30)
        time.sleep(1.0)
        frozen = kill_and_time(d, tr, signal.SIGSTOP)

    print("reconfleet daemon benchmark (3 simulated vehicles, loopback, "
          f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.2f})")
    print(f"  telemetry arrival -> subscriber: {fmt_ms(lat_arrival)}   (target p99 <= 50 ms)")
    print(f"  telemetry publish -> subscriber: {fmt_ms(lat_publish)}   ({repeats} re-sends of a "
          "stalled vehicle's last sample not counted above)")
    print(f"  command round trip, rejected:   {fmt_ms(rtt_reject)}   (target p99 < 100 ms)")
    print(f"  command round trip, pause/resume: {fmt_ms(rtt_real)}")
    print("  liveliness loss after SIGKILL: " + ", ".join(f"{k:.2f} s" for k in kills)
          + f"   (max {max(kills):.2f} s, target < 3 s; lease 2000 ms)")
    print(f"  liveliness loss of a frozen daemon (SIGSTOP, lease expiry): {frozen:.2f} s")
    print(f"  daemon event-loop lag (max per 250 ms status): p50={pct(lag_window, 50):.1f} ms "
          f"p99={pct(lag_window, 99):.1f} ms max={max(lag_window, default=0):.1f} ms")
    print(f"  daemon CPU while flying: {100 * cpu:.1f} % of one core (state at end: {state})")
    shutil.rmtree(tmp, ignore_errors=True)
    ok = (pct(lat_arrival, 99) <= 0.050 and pct(rtt_reject, 99) < 0.100
          and max([*kills, frozen]) < 3.0)
    print("  targets met" if ok else "  TARGETS NOT MET")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
