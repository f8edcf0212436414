"""Suite-wide pytest hooks.

The suite runs in parallel workers (``deploy/dev.sh test``: pytest-xdist ``--dist loadgroup``).
Every test file is one work unit (the tests of a file run in one worker, one after the other, so
a file's module fixtures, daemons and PX4 instances stay its own), except the files in
``SPLIT``: their tests are independent minutes-long flights on free ports, each its own unit, so
that they run side by side instead of one after the other in one worker.

xdist hands the units out in the order they are collected, one ahead per worker, once
``loadscopereorder`` is off (by default xdist reorders the units by their number of tests, most
first: the one-test units of the longest flights would start last and run alone at the end).
The units of ``LONGEST_S`` go first, longest first (longest-processing-time scheduling), the
other units after them in collection order; within a file the order is unchanged.
"""

from __future__ import annotations

import pytest
from suite_timing import register as register_suite_timing

#: worker-seconds of the longest work units (file, or file::test for the ``SPLIT`` files) on the
#: idle 2-core machine: only their order matters, so keep the list roughly current when a long
#: test is added or cut. From ``bench/bench_suite.py`` (per-unit wall, 2026-12-24 12:10 at load
#: ~15, scaled by 0.36, the idle / loaded ratio of the suite's span; never below the idle
#: ``--durations`` figure of the real-time flights; PX4 SIH for the px4-marked files)
LONGEST_S: dict[str, float] = {
    "test_fly_px4.py": 240.0,
    "test_vt_replan.py": 190.0,
    "test_vt_sorties.py": 125.0,
    "test_sim_fidelity_px4.py": 120.0,
    "test_search_mission.py": 95.0,
    "test_plan_prune_captures.py": 80.0,
    "test_daemon_e2e.py::test_plan_fly_pause_resume_abort": 75.0,
    "test_ops_demo.py::test_readme_demo_command_flies_and_reports": 70.0,
    "test_fly_faults.py": 65.0,
    "test_vt_daemon_recovery.py": 65.0,
    "test_daemon_replan.py": 55.0,
    "test_daemon_recovery.py": 50.0,
    "test_fly_dropout.py": 50.0,
    "test_ops_demo.py::test_interrupted_demo_lands_the_fleet_and_leaves_nothing_running": 50.0,
    "test_ops_report.py": 50.0,
    "test_vt_daemon_flight.py": 50.0,
    "test_fly_mission.py": 45.0,
    "test_daemon_e2e.py::test_sigterm_mid_flight_lands_the_fleet": 40.0,
    "test_daemon_flood.py": 35.0,
    "test_plan_gain_gsd.py": 35.0,
    "test_ops_watch.py": 30.0,
    "test_preflight_single_autopilot.py": 30.0,
    "test_sim_fidelity_link.py": 30.0,
    "test_sim_mavsdk.py": 30.0,
    "test_vt_faults.py": 30.0,
    "test_fly_freeze.py": 25.0,
    "test_plan_reaim_captures.py": 25.0,
    "test_surface_groups.py": 25.0,
    "test_ops_cmd.py": 20.0,
    "test_recon_loop_box.py": 20.0,
    "test_vt_keep_landing.py": 20.0,
    "test_capture_interval.py": 15.0,
    "test_daemon_service.py": 15.0,
    "test_daemon_spoofing.py": 15.0,
    "test_plan_budget.py": 15.0,
    "test_plan_capture_gain.py": 15.0,
    "test_vt_correction_safety.py": 15.0,
    "test_vt_mission.py": 15.0,
    "test_faces.py": 10.0,
    "test_fly_offboard_entry.py": 10.0,
    "test_fly_px4_rules.py": 10.0,
    "test_plan_gate.py": 10.0,
    "test_vt_send_whole.py": 10.0,
}

#: files whose tests share nothing (no module fixture, each flight on its own free ports and
#: processes): one work unit per test. The PX4 files are not among them: their tests share PX4
#: instance numbers (one boot for test_fly_px4, instance PX4_INSTANCE_BASE for the fidelity
#: tests), so they must not run side by side.
SPLIT = frozenset({"test_ops_demo.py", "test_daemon_e2e.py"})


def unit_of(item: pytest.Item) -> str:
    """The work unit of ``item``: its file name, or file::test for the ``SPLIT`` files."""
    name = item.path.name
    return f"{name}::{item.name}" if name in SPLIT else name


def pytest_configure(config: pytest.Config) -> None:
    register_suite_timing(config)  # opt-in: RECONFLEET_SUITE_TIMING=DIR (bench/bench_suite.py)
    if hasattr(config.option, "loadscopereorder"):  # pytest-xdist: keep the order made below
        config.option.loadscopereorder = False


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    # sorted() is stable: tests keep their order within a file, other files theirs
    items[:] = sorted(items, key=lambda it: -LONGEST_S.get(unit_of(it), 0.0))
    for it in items:
        if it.path.name not in SPLIT:
            it.add_marker(pytest.mark.xdist_group(it.path.name))
