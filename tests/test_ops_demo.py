"""``reconfleet demo`` end to end: the README command ``bash deploy/dev.sh demo`` (with
``--quick``: one search per vehicle, about 30 s of flight), and an interrupted demo (SIGINT
mid-flight: the daemon lands the fleet, everything stops, nothing is left running)."""

from __future__ import annotations

import json
import re
import signal
import subprocess
from pathlib import Path

import pytest
from ops_helpers import PY, REPO, child_env, sigint_default
from process_helpers import processes_in_group, processes_mentioning, wait_child

from daemon.cli.file_events import FileEvents

# hang guards only (the waits end on the demo's output or exit): a --quick demo takes about a
# minute on an idle machine, much longer beside busy loops
DEMO_GUARD_S = 600.0
pytestmark = pytest.mark.timeout(2 * DEMO_GUARD_S)


def _mission_dir(out: Path) -> Path:
    dirs = [d for d in (out / "missions").iterdir() if d.is_dir() and d.name != "plans"]
    assert len(dirs) == 1, dirs
    return dirs[0]


@pytest.mark.slow
def test_readme_demo_command_flies_and_reports(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    r = subprocess.run(["bash", str(REPO / "deploy" / "dev.sh"), "demo", "--quick", "--no-live",
                        "--out", str(out)], capture_output=True, text=True, cwd=tmp_path,
                       env=child_env(), timeout=DEMO_GUARD_S)
    text = r.stdout + r.stderr
    assert r.returncode == 0, text[-4000:]
    for s in ("cmd/plan: ok", "cmd/start: ok", "mission state EXECUTING", "mission state LANDED",
              "report "):
        assert s in text, s
    md = _mission_dir(out)
    assert f"mission directory {md}" in text.replace("\n", "")
    summary = json.loads((md / "summary.json").read_text())
    assert summary["outcome"] == "landed"
    assert summary["captures_taken"] == summary["captures_planned"] > 0
    png = (md / "report.png").read_bytes()
    assert png.startswith(b"\x89PNG") and len(png) < 500_000
    assert "base64," in (md / "report.html").read_text()
    assert (out / "demo-scene.ply").stat().st_size > 0
    assert processes_mentioning(str(out / "demo-config.yaml")) == []


@pytest.mark.slow
def test_interrupted_demo_lands_the_fleet_and_leaves_nothing_running(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    log = tmp_path / "demo.log"
    with log.open("wb") as f:
        p = subprocess.Popen([PY, "-m", "daemon.cli", "demo", "--quick", "--no-live", "--out",
                              str(out)], stdout=f, stderr=subprocess.STDOUT, cwd=tmp_path,
                             env=child_env(), start_new_session=True,
                             preexec_fn=sigint_default)
    try:
        # the demo's log, looked at again at every write to it (inotify), or its early exit
        with FileEvents(tmp_path) as files:
            files.wait(lambda: p.poll() is not None or
                       "mission state EXECUTING" in log.read_text(), DEMO_GUARD_S)
        assert "mission state EXECUTING" in log.read_text(), log.read_text()[-3000:]
        pids = processes_mentioning(str(out / "demo-config.yaml"))
        assert len(pids) == 1  # the daemon; its planning worker is in its process group
        assert len(processes_in_group(pids[0])) >= 2
        p.send_signal(signal.SIGINT)
        wait_child(p, DEMO_GUARD_S)
    finally:
        if p.poll() is None:
            p.kill()
            wait_child(p, 10)
    text = log.read_text()
    assert p.returncode == 130, text[-3000:]
    assert "interrupted: the daemon pauses, holds and lands the fleet" in text
    assert re.search(r"mission state (RETURNING|LANDED|ABORTED)", text)
    assert "the daemon exited (status 0)" in text
    assert processes_mentioning(str(out / "demo-config.yaml")) == []
    assert processes_in_group(pids[0]) == []
    md = _mission_dir(out)
    summary = json.loads((md / "summary.json").read_text())
    landed = summary.get("landed") or {}  # one summary format (daemon.service.fly_runner)
    assert landed and all(landed.values()), summary
