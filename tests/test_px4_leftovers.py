"""tests/px4_helpers.stop_leftover_px4: the PX4 processes a killed run left on the instance
numbers a new run is about to use are found by their command line (``bin/px4 -i K``) and
killed; PX4 on other instance numbers is left alone (stand-ins named bin/px4, no PX4 needed)."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from process_helpers import KILL_GUARD_S, wait_child
from px4_helpers import px4_instances_running, stop_leftover_px4

#: instance numbers no test or helper of this project uses (the suite's are 5 and 20-23)
INSTANCES = (97, 98)
OTHER = 96


@pytest.fixture
def stand_ins(tmp_path: Path) -> Iterator[dict[int, subprocess.Popen[bytes]]]:
    """A process whose argv is ``<tmp>/bin/px4 -c ... -i K -d etc`` per instance K (python
    sleeping under PX4's name, as sih_start.sh's ``exec "$PX4_BIN" -i "$k" -d`` reads)."""
    name = str(tmp_path / "bin" / "px4")
    procs = {k: subprocess.Popen([name, "-c", "import time; time.sleep(300)", "-i", str(k),
                                  "-d", "etc"], executable=sys.executable)
             for k in (*INSTANCES, OTHER)}
    try:
        yield procs
    finally:
        for p in procs.values():
            p.kill()
            wait_child(p, KILL_GUARD_S)


def test_leftovers_on_the_instances_are_killed_and_others_kept(
        stand_ins: dict[int, subprocess.Popen[bytes]]) -> None:
    running = px4_instances_running(range(OTHER, INSTANCES[-1] + 1))
    assert running == {p.pid: k for k, p in stand_ins.items()}
    killed = stop_leftover_px4(range(INSTANCES[0], INSTANCES[-1] + 1))
    assert killed == sorted(stand_ins[k].pid for k in INSTANCES)
    for k in INSTANCES:
        assert wait_child(stand_ins[k], KILL_GUARD_S) is not None, f"instance {k} still runs"
    assert stand_ins[OTHER].poll() is None, "PX4 on another instance number was killed"
    assert px4_instances_running(range(INSTANCES[0], INSTANCES[-1] + 1)) == {}
    assert stop_leftover_px4(range(INSTANCES[0], INSTANCES[-1] + 1)) == []
