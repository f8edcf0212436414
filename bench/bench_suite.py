"""Where the test suite's time goes: CPU seconds per test and work unit, the CPU floor, the tail.

    RECONFLEET_SUITE_TIMING=/tmp/suite-a env -u PX4_BUILD_DIR bash deploy/dev.sh test
    .venv/bin/python bench/bench_suite.py /tmp/suite-a [--top 30] [--json-out F]

tests/suite_timing.py (opt-in through ``RECONFLEET_SUITE_TIMING``) writes one JSON file per
xdist worker: per test its wall seconds and the worker's CPU seconds (its own, threads
included, and its waited-for children's: daemons, CLI runs) over the test's setup, call and
teardown. CPU seconds barely move with the machine's load; wall seconds do. This prints

- the totals: CPU of all workers (tests, and the whole worker sessions with collection and
  imports), the number of tests;
- the two bounds on the suite's wall time with ``--cores`` cores: total CPU / cores (the CPU
  floor) and the longest work unit (an xdist group runs in one worker, its tests one after the
  other: the longest chain), in wall and in CPU seconds;
- the schedule: per worker its end, and the tail (the last unit to start, when it started and
  how long it ran; the gap between the first and the last worker to finish);
- the top tests by CPU and by wall.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def load(folder: Path) -> list[dict[str, Any]]:
    """The worker documents of ``folder`` (the xdist controller's, without tests, left out
    when workers are there: its children are the workers)."""
    docs = [json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))]
    workers = [d for d in docs if d["worker"] != "main"]
    return workers or docs


def summary(docs: list[dict[str, Any]], cores: int) -> dict[str, Any]:
    """Totals, bounds, schedule and per-test rows of one run."""
    tests = [dict(t, worker=d["worker"]) for d in docs for t in d["tests"]]
    for t in tests:
        t["cpu_s"] = t["cpu_self_s"] + t["cpu_children_s"]
    t0 = min(d["start_unix_s"] for d in docs)
    units: dict[str, dict[str, float]] = defaultdict(lambda: {"wall_s": 0.0, "cpu_s": 0.0,
                                                              "start_s": float("inf")})
    for t in tests:
        u = units[t["group"]]
        u["wall_s"] += t["wall_s"]
        u["cpu_s"] += t["cpu_s"]
        u["start_s"] = min(u["start_s"], t["start_unix_s"] - t0)
    cpu_tests_s = sum(t["cpu_s"] for t in tests)
    cpu_sessions_s = sum(d["session_cpu_self_s"] + d["session_cpu_children_s"] for d in docs)
    longest_wall = max(units.items(), key=lambda kv: kv[1]["wall_s"])
    longest_cpu = max(units.items(), key=lambda kv: kv[1]["cpu_s"])
    ends = sorted((d["end_unix_s"] - t0, d["worker"]) for d in docs)
    last = max(units.items(), key=lambda kv: kv[1]["start_s"])
    return {
        "n_tests": len(tests), "n_units": len(units), "workers": len(docs), "cores": cores,
        "cpu_tests_s": cpu_tests_s, "cpu_sessions_s": cpu_sessions_s,
        "cpu_floor_s": cpu_sessions_s / cores,
        "longest_unit_wall": (longest_wall[0], longest_wall[1]["wall_s"]),
        "longest_unit_cpu": (longest_cpu[0], longest_cpu[1]["cpu_s"]),
        "worker_end_s": ends, "tail_s": ends[-1][0] - ends[0][0],
        "last_unit": (last[0], last[1]["start_s"], last[1]["wall_s"]),
        "span_s": ends[-1][0],
        "units": dict(units), "tests": tests,
    }


def _short(nodeid: str, width: int = 88) -> str:
    s = nodeid.removeprefix("tests/")
    return s if len(s) <= width else s[:width - 3] + "..."


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path, help="the RECONFLEET_SUITE_TIMING folder of one run")
    ap.add_argument("--cores", type=int, default=2)
    ap.add_argument("--top", type=int, default=30)
    ap.add_argument("--json-out", type=Path, help="write the summary (without rows) here")
    a = ap.parse_args()
    docs = load(a.folder)
    if not docs:
        print(f"no timing files in {a.folder}", file=sys.stderr)
        return 1
    s = summary(docs, a.cores)
    print(f"{s['n_tests']} tests, {s['n_units']} work units, {s['workers']} workers, "
          f"{s['cores']} cores")
    print(f"CPU: tests {s['cpu_tests_s']:.0f} s, worker sessions {s['cpu_sessions_s']:.0f} s "
          f"-> CPU floor {s['cpu_floor_s']:.0f} s ({s['cpu_floor_s'] / 60:.2f} min)")
    name, w = s["longest_unit_wall"]
    print(f"longest unit (wall): {w:.0f} s  {_short(name)}")
    name, c = s["longest_unit_cpu"]
    print(f"longest unit (CPU):  {c:.0f} s  {_short(name)}")
    print(f"span {s['span_s']:.0f} s; workers end at "
          + ", ".join(f"{e:.0f} s ({w})" for e, w in s["worker_end_s"])
          + f"; tail {s['tail_s']:.0f} s")
    name, st, w = s["last_unit"]
    print(f"last unit to start: at {st:.0f} s, {w:.0f} s wall  {_short(name)}")
    print(f"\ntop {a.top} units by wall (s): wall  CPU  start")
    for name, u in sorted(s["units"].items(), key=lambda kv: -kv[1]["wall_s"])[:a.top]:
        print(f"  {u['wall_s']:6.1f} {u['cpu_s']:6.1f} {u['start_s']:6.0f}  {_short(name)}")
    print(f"\ntop {a.top} tests by CPU (s): CPU (self + children)  wall")
    for t in sorted(s["tests"], key=lambda t: -t["cpu_s"])[:a.top]:
        print(f"  {t['cpu_s']:6.1f} ({t['cpu_self_s']:5.1f} + {t['cpu_children_s']:5.1f}) "
              f"{t['wall_s']:6.1f}  {_short(t['nodeid'])}")
    print(f"\ntop {a.top} tests by wall (s): wall  CPU")
    for t in sorted(s["tests"], key=lambda t: -t["wall_s"])[:a.top]:
        print(f"  {t['wall_s']:6.1f} {t['cpu_s']:6.1f}  {_short(t['nodeid'])}")
    if a.json_out:
        a.json_out.write_text(json.dumps({k: v for k, v in s.items() if k != "tests"},
                                         indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
