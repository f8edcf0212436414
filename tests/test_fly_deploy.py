"""deploy/: the example configs load, and px4-sitl-fleet.sh starts N instances with their own
homes and stops exactly the processes it started (checked with a stand-in px4 binary)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from process_helpers import wait_child

from daemon.cli.file_events import FileEvents
from daemon.config import load_config
from planner.frames import geodetic_to_enu
from planner.params import GeoOrigin

ROOT = Path(__file__).resolve().parents[1]
START_GUARD_S = 120.0  # a hang guard: the script runs python (imports)

FAKE_PX4 = """#!/bin/sh
# stand-in for PX4: records its arguments and home, then runs until killed; the record is
# written whole and renamed into place, so a reader never sees it half-written
echo "$@ $PX4_SIM_MODEL $PX4_HOME_LAT $PX4_HOME_LON $PX4_HOME_ALT" > started.txt.part
mv started.txt.part started.txt
exec sleep 300
"""


@pytest.mark.parametrize("name", ["sim-fleet.yaml", "px4-sitl.yaml"])
def test_example_configs_load(name: str) -> None:
    cfg = load_config(ROOT / "deploy" / name)
    assert [v.system_id for v in cfg.fleet.vehicles] == [1, 2, 3]
    assert [v.url for v in cfg.fleet.vehicles] == [f"udpin://127.0.0.1:{14540 + i}"
                                                    for i in range(3)]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_sitl_script_starts_homes_and_stops_its_processes(tmp_path: Path) -> None:
    build = tmp_path / "build"
    (build / "bin").mkdir(parents=True)
    (build / "etc").mkdir()
    px4 = build / "bin" / "px4"
    px4.write_text(FAKE_PX4)
    px4.chmod(0o755)
    run = tmp_path / "run"
    env = {**os.environ, "PX4_BUILD_DIR": str(build), "PX4_SITL_RUN_DIR": str(run),
           "PYTHON": sys.executable}
    files = FileEvents(tmp_path)
    proc = subprocess.Popen(["bash", str(ROOT / "deploy" / "px4-sitl-fleet.sh"), "3", "-c",
                             str(ROOT / "deploy" / "px4-sitl.yaml")], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # on the files the script and its instances write (inotify), re-checking whether the
        # script exited (a script that fails before writing anything fails at the guard)
        def started() -> bool:
            return proc.poll() is not None or (
                len(list(run.glob("instance_*/started.txt"))) == 3 and (run / "pids").exists())

        assert files.wait(started, START_GUARD_S), "the script did not start 3 instances"
        assert proc.poll() is None, proc.communicate()
        pids = [int(p) for p in (run / "pids").read_text().split()]
        assert len(pids) == 3 and all(_alive(p) for p in pids)
        cfg = load_config(ROOT / "deploy" / "px4-sitl.yaml")
        homes = []
        for i in range(3):
            words = (run / f"instance_{i}" / "started.txt").read_text().split()
            assert words[:4] == ["-i", str(i), "-d", str(build / "etc")]
            assert words[4] == "sihsim_quadx"
            homes.append([float(w) for w in words[5:8]])
        enu = geodetic_to_enu(homes, cfg.scene.origin or GeoOrigin())
        assert len({tuple(round(c, 1) for c in p) for p in enu}) == 3  # three distinct homes
        bystander = subprocess.Popen(["sleep", "300"])  # not started by the script
        proc.send_signal(signal.SIGTERM)
        assert wait_child(proc, 15) is not None  # woken by its exit
        assert not any(_alive(p) for p in pids)
        assert bystander.poll() is None
        bystander.kill()
        bystander.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()  # killed: reaped at once
        files.close()


def test_sitl_script_refuses_without_build_dir() -> None:
    env = {k: v for k, v in os.environ.items() if k != "PX4_BUILD_DIR"}
    res = subprocess.run(["bash", str(ROOT / "deploy" / "px4-sitl-fleet.sh"), "3"], env=env,
                         capture_output=True, text=True, timeout=10)
    assert res.returncode != 0 and "PX4_BUILD_DIR" in res.stderr
