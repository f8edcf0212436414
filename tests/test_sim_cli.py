"""``reconfleet sim``: where the vehicles stand, what it prints, clean exits, bad input."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from mavlink_gcs import RawGcs
from process_helpers import wait_child
from sim_helpers import free_base_port

from daemon.cli import main
from planner.frames import enu_to_geodetic
from planner.params import GeoOrigin

ORIGIN = GeoOrigin(lat=47.0, lon=8.0, alt=400.0)


def _plan_file(tmp: Path) -> Path:
    vehicles = []
    for i, (x, y) in enumerate([(5.0, -30.0), (25.0, -30.0)]):
        seg = {"t0": 0.0, "T": 5.0, "x": [x, 0, 0, 0, 0, 0], "y": [y, 0, 0, 0, 0, 0],
               "z": [6.0, 0, 0, 0, 0, 0], "yaw": [0.0, 0, 0, 0, 0, 0]}
        vehicles.append({"id": f"cam{i + 1}", "launch": [x, y, 0.0],
                         "trajectory": {"segments": [seg]}, "captures": []})
    doc = {"schema": "reconfleet.plan/1",
           "frame": {"type": "ENU", "origin": ORIGIN.model_dump()},
           "scene": {"path": None, "sha256": "0" * 64, "name": "test"},
           "params": {}, "vehicles": vehicles, "metrics": {}}
    p = tmp / "plan.json"
    p.write_text(json.dumps(doc))
    return p


def _home(line: str) -> tuple[float, float, float]:
    parts = line.split("home ")[1].split()
    return float(parts[0]), float(parts[1]), float(parts[2])


def _same_home(line: str, want: object) -> bool:
    lat, lon, alt = _home(line)
    w = [float(x) for x in want]  # type: ignore[attr-defined]
    return abs(lat - w[0]) < 1e-6 and abs(lon - w[1]) < 1e-6 and abs(alt - w[2]) < 0.01


def test_default_demo_launch_points_and_heartbeats(capsys: pytest.CaptureFixture[str]) -> None:
    base = free_base_port(2)
    gcs = RawGcs(base)
    try:
        assert main(["sim", "--vehicles", "2", "--base-port", str(base), "--duration", "1.2",
                     "--profile", "fast"]) == 0
        msgs = gcs.recv(0.2)
    finally:
        gcs.close()
    out = capsys.readouterr().out.splitlines()
    lines = [ln for ln in out if ln.startswith("uav")]
    assert len(lines) == 2
    assert f"sysid 1 -> udp 127.0.0.1:{base} " in lines[0]
    assert f"sysid 2 -> udp 127.0.0.1:{base + 1} " in lines[1]
    from planner.scene import default_launch_points

    want = enu_to_geodetic(default_launch_points("demo", 2), GeoOrigin())
    for ln, w in zip(lines, want, strict=True):
        assert _same_home(ln, w)
    # what vehicle 1 sent while it ran is still queued on our socket
    assert any(m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1 for _, m in msgs)


def test_default_profile_is_px4_sih_silent_while_booting() -> None:
    base = free_base_port(1)
    gcs = RawGcs(base)
    try:  # PX4 SIH sends nothing for its first ~7 s (its startup scripts run)
        assert main(["sim", "--vehicles", "1", "--base-port", str(base), "--duration", "1.0",
                     "--battery", "sih"]) == 0
        msgs = gcs.recv(0.2)
    finally:
        gcs.close()
    assert msgs == []


def test_plan_launch_points(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    base = free_base_port(2)
    plan = _plan_file(tmp_path)
    assert main(["sim", "--plan", str(plan), "--base-port", str(base), "--duration", "0.3"]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("cam")]
    assert len(lines) == 2
    want = enu_to_geodetic([[5.0, -30.0, 0.0], [25.0, -30.0, 0.0]], ORIGIN)
    for ln, w in zip(lines, want, strict=True):
        assert _same_home(ln, w)


def test_config_launch_points_and_ports(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    base = free_base_port(2)
    cfg = tmp_path / "fleet.yaml"
    cfg.write_text(
        "scene:\n  origin: {lat: 46.5, lon: 7.5, alt: 600.0}\n"
        "fleet:\n  vehicles:\n"
        f"    - {{id: a, url: 'udpin://127.0.0.1:{base + 1}', system_id: 7,"
        " launch_enu_m: [0.0, 10.0, 0.0]}\n"
        f"    - {{id: b, url: 'udpin://127.0.0.1:{base}', system_id: 8,"
        " launch_enu_m: [10.0, 0.0, 0.0], has_camera: false}\n")
    assert main(["sim", "-c", str(cfg), "--duration", "0.3"]) == 0
    out = capsys.readouterr().out.splitlines()
    a = next(ln for ln in out if ln.startswith("a:"))
    b = next(ln for ln in out if ln.startswith("b:"))
    assert f"sysid 7 -> udp 127.0.0.1:{base + 1} " in a
    assert f"sysid 8 -> udp 127.0.0.1:{base} " in b and "(no camera)" in b
    want = enu_to_geodetic([0.0, 10.0, 0.0], GeoOrigin(lat=46.5, lon=7.5, alt=600.0))
    assert _same_home(a, want)


@pytest.mark.parametrize("argv", [["--fault", "uav1:warp:1"], ["--fault", "uav7:slow:1:0.5"],
                                  ["--vehicles", "12"], ["--plan", "/nonexistent/plan.json"]])
def test_bad_input_is_one_line_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "--duration", "0.1", "--base-port", str(free_base_port(3)), *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("reconfleet: error:") and len(err.strip().splitlines()) == 1


def test_sigterm_stops_cleanly() -> None:
    base = free_base_port(1)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "daemon.cli", "sim", "-n", "1",
                             "--base-port", str(base)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env,
                            cwd=Path(__file__).resolve().parents[1])
    try:
        assert proc.stdout is not None
        # (daemon.cli's rich log handler writes to stdout too: skip its lines)
        lines: list[str] = []
        while len(lines) < 20 and not any(ln.startswith("uav1: sysid 1") for ln in lines):
            lines.append(proc.stdout.readline())
        assert lines[-1].startswith("uav1: sysid 1"), lines  # (its SIGTERM handler is set)
        proc.send_signal(signal.SIGTERM)
        assert wait_child(proc, 10) == 0  # woken by its exit
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
