"""Print one line per PX4 SITL instance: ``instance system_id lat lon alt`` (the vehicle's home).

The homes are the launch points ``reconfleet sim`` would use for the same arguments (a plan's
launch points, a config's ``launch_enu_m`` or its scene's default launch points), converted to
geodetic through planner.frames, so the preflight's home check passes. Used by
``deploy/px4-sitl-fleet.sh``.

    python deploy/px4_sitl_homes.py -n 3 [-c CONFIG] [--plan PLAN.json]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

# the same launch points as `reconfleet sim`
from daemon.cli.sim_cmd import _specs_from_args


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("-n", "--vehicles", type=int, default=None)
    p.add_argument("-c", "--config")
    p.add_argument("--plan")
    args = p.parse_args(argv)
    try:
        specs = _specs_from_args(args)
    except Exception as err:  # one line, no traceback, for the shell script
        print(f"px4_sitl_homes: {err}", file=sys.stderr)
        return 2
    for i, s in enumerate(specs):
        if s.system_id != i + 1:
            print(f"px4_sitl_homes: vehicle {s.id} has system id {s.system_id}; PX4 SITL "
                  f"instance {i} has {i + 1}", file=sys.stderr)
            return 2
        print(f"{i} {s.system_id} {s.home.lat:.9f} {s.home.lon:.9f} {s.home.alt:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
