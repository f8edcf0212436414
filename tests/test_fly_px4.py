"""The integration scenario of test_fly_mission against real PX4 SITL (SIH), when PX4_BUILD_DIR
points at a PX4 SITL build; skipped otherwise. Uses PX4's fixed ports 14540-14542."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from planner.planfile import write_plan

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import synthetic_plan

ROOT = Path(__file__).resolve().parents[1]
pytestmark = [pytest.mark.px4, pytest.mark.slow,
              pytest.mark.skipif(not os.environ.get("PX4_BUILD_DIR"),
                                 reason="PX4_BUILD_DIR not set (no PX4 SITL build)")]


def test_px4_sitl_three_vehicles_fly_the_synthetic_plan(tmp_path: Path) -> None:
    plan = synthetic_plan(3, n_captures=3)
    plan_path = tmp_path / "synthetic.plan.json"
    write_plan(plan, plan_path)
    cfg = yaml.safe_load((ROOT / "deploy" / "px4-sitl.yaml").read_text())
    cfg["missions_dir"] = str(tmp_path / "missions")
    cfg_path = tmp_path / "px4.yaml"
    cfg_path.write_text(yaml.safe_dump(cfg))
    run_dir = tmp_path / "sitl"
    sitl = subprocess.Popen(
        ["bash", str(ROOT / "deploy" / "px4-sitl-fleet.sh"), "3", "--plan", str(plan_path)],
        env={**os.environ, "PX4_SITL_RUN_DIR": str(run_dir), "PYTHON": sys.executable},
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(8.0)  # SIH is healthy 3-5 s after boot
        assert sitl.poll() is None, sitl.communicate()[1][-2000:]
        fly = subprocess.run(
            [sys.executable, "-m", "daemon.cli", "fly", str(plan_path), "-c", str(cfg_path)],
            cwd=tmp_path, capture_output=True, text=True, timeout=240,
            env={**os.environ, "PYTHONPATH": str(ROOT)})
    finally:
        sitl.send_signal(signal.SIGTERM)
        sitl.wait(timeout=30)
    assert fly.returncode == 0, fly.stderr[-3000:]
    (mdir,) = list((tmp_path / "missions").iterdir())
    summary = json.loads((mdir / "summary.json").read_text())
    assert summary["success"] and summary["captures_taken"] == 9
    assert summary["tracking_rms_m_overall"] <= 1.0
    pids = [int(p) for p in (run_dir / "pids").read_text().split()]
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
