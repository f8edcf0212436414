"""Suite-wide pytest hooks.

The suite runs in parallel workers, one test file per worker at a time (``deploy/dev.sh test``:
pytest-xdist ``--dist loadfile``), and xdist hands the files out in collection order. The files
whose flights take minutes go first, so that they do not start last and leave the other workers
idle at the end of the run; within a file the order is unchanged.
"""

from __future__ import annotations

import pytest

#: test files of the long real-time flights, longest first (measured in CI runs: the README demo
#: ~160 s, daemon end to end ~110 s per flight, PX4 SIH ~4 min for the module)
LONG_FIRST = (
    "test_ops_demo.py",
    "test_fly_px4.py",
    "test_daemon_e2e.py",
    "test_sim_fidelity_px4.py",
    "test_daemon_recovery.py",
    "test_fly_faults.py",
    "test_fly_mission.py",
    "test_ops_report.py",
    "test_daemon_flood.py",
    "test_search_mission.py",
)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    rank = {name: i for i, name in enumerate(LONG_FIRST)}
    # sorted() is stable: tests keep their order within a file, other files theirs
    items[:] = sorted(items, key=lambda it: rank.get(it.path.name, len(LONG_FIRST)))
