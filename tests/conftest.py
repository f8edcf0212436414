"""Suite-wide pytest hooks.

The suite runs in parallel workers (``deploy/dev.sh test``: pytest-xdist ``--dist loadgroup``).
Every test file is one work unit (the tests of a file run in one worker, one after the other, so
a file's module fixtures, daemons and PX4 instances stay its own), except the files in
``SPLIT``: their tests are independent minutes-long flights on free ports, each its own unit, so
that they run side by side instead of one after the other in one worker. xdist hands the units
out in collection order: the files whose flights take minutes go first, so that they do not
start last and leave the other workers idle at the end of the run; within a file the order is
unchanged.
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

#: files whose tests share nothing (no module fixture, each flight on its own free ports and
#: processes): one work unit per test. The PX4 files are not among them: their tests share PX4
#: instance numbers (one boot for test_fly_px4, instance PX4_INSTANCE_BASE for the fidelity
#: tests), so they must not run side by side.
SPLIT = frozenset({"test_ops_demo.py", "test_daemon_e2e.py"})


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    rank = {name: i for i, name in enumerate(LONG_FIRST)}
    # sorted() is stable: tests keep their order within a file, other files theirs
    items[:] = sorted(items, key=lambda it: rank.get(it.path.name, len(LONG_FIRST)))
    for it in items:
        if it.path.name not in SPLIT:
            it.add_marker(pytest.mark.xdist_group(it.path.name))
