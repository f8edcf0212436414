"""Two code trees' planning time side by side (issue 13 part 2): fresh processes of
bench/bench_plan_speed.py, alternating A, B, A, B, ..., each beside the bare 50 Hz timer floor
(bench/bench_timer.py's ``timer_lateness``, run in this otherwise idle parent while the child
plans), and the plans compared byte for byte.

    .venv/bin/python bench/bench_plan_ab.py town --a /work/main --b . --pairs 5
    .venv/bin/python bench/bench_plan_ab.py town --b . --pairs 10      # one tree only
    .venv/bin/python bench/bench_plan_ab.py town --a . --b . --set-b search.gain_threads=1

Prints one JSON line per process (tree, wall, process CPU, calling-thread CPU, load before and
after, floor p99 ms), then per tree the median and range of each, the ratios B / A of the
medians, and whether every plan's vehicles are identical to the first one's (--compare of
bench_plan_speed). Plans go to --out-dir (default /tmp/bench_plan_ab).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent)]

from bench_plan_speed import compare  # noqa: E402
from bench_timer import timer_lateness  # noqa: E402

from fleet.stream import percentile  # noqa: E402

FLOOR_RATE_HZ = 50.0
FIELDS = ("wall_s", "cpu_s", "main_cpu_s")


class _Done:
    """``timer_lateness``'s stop: true once the child process has ended."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.proc = proc

    def poll(self) -> bool:
        return self.proc.poll() is not None


def run_one(tree: str, scene: str, out: Path, sets: list[str]) -> dict[str, Any]:
    """One fresh process of bench_plan_speed on ``tree`` (its PYTHONPATH), the floor beside it."""
    env = dict(os.environ, PYTHONPATH=str(Path(tree).resolve()))
    cmd = [sys.executable, str(HERE / "bench_plan_speed.py"), scene, "--out", str(out)]
    for s in sets:
        cmd += ["--set", s]
    load0 = os.getloadavg()[0]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, text=True)
    late = timer_lateness(FLOOR_RATE_HZ, 3600.0, _Done(proc))
    stdout, _ = proc.communicate()
    if proc.returncode != 0:
        raise SystemExit(f"{tree}: bench_plan_speed failed ({proc.returncode})")
    row = json.loads(stdout.strip().splitlines()[-1])
    row.update(tree=tree, load_before=round(load0, 2), load=round(row["load"], 2),
               floor_p99_ms=round(1e3 * percentile(late, 99), 2))
    return row


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {"n": len(rows)}
    for f in (*FIELDS, "floor_p99_ms", "load"):
        v = [r[f] for r in rows]
        out[f] = {"median": round(statistics.median(v), 2), "min": min(v), "max": max(v)}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", nargs="?", default="town")
    ap.add_argument("--a", default=None, help="tree A (e.g. /work/main); none: B only")
    ap.add_argument("--b", default=str(HERE.parent), help="tree B (default: this one)")
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--set", action="append", default=[], metavar="MODEL.FIELD=JSON",
                    help="a parameter for both trees' plans")
    ap.add_argument("--set-b", action="append", default=[], metavar="MODEL.FIELD=JSON",
                    help="a parameter for B's plans only (A vs B: one tree, two settings)")
    ap.add_argument("--out-dir", default="/tmp/bench_plan_ab")
    args = ap.parse_args(argv)
    out_dir = Path(args.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    trees = {"A": args.a, "B": args.b} if args.a else {"B": args.b}
    rows: dict[str, list[dict[str, Any]]] = {k: [] for k in trees}
    plans: list[Path] = []
    for i in range(args.pairs):
        for key, tree in trees.items():
            path = out_dir / f"{args.scene}_{key}{i}.json"
            row = run_one(tree, args.scene, path,
                          args.set + (args.set_b if key == "B" else []))
            print(json.dumps({"run": f"{key}{i}", **row}), flush=True)
            rows[key].append(row)
            plans.append(path)
    sums = {k: summary(v) for k, v in rows.items()}
    for k, s in sums.items():
        print(json.dumps({"tree": trees[k], "key": k, **s}))
    if "A" in sums:
        print(json.dumps({"ratio_B_over_A_of_medians": {
            f: round(sums["B"][f]["median"] / sums["A"][f]["median"], 3) for f in FIELDS}}))
    same = all([compare(str(plans[0]), str(p)) for p in plans[1:]])
    print(json.dumps({"plans_identical": same, "n_plans": len(plans)}))
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
