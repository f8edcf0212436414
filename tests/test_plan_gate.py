"""The gate before anything arms (issue 10, part 1): ``reconfleet fly`` runs the full validity
check under the config in force before it writes a mission directory or connects a vehicle.

Real files, the real CLI in a subprocess, the simulated fleet listening on 127.0.0.1: a plan
edited so that uav2 flies 1 m beside uav1 is refused with the reason and no vehicle ever hears
from the ground station (so none can arm); a plan planned with a smaller d_safe than the config's,
and one marked incomplete, are refused; ``--accept-incomplete`` lets the incomplete one through.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from gate_helpers import beside, short, squares_plan, weak

from daemon.cli import main
from daemon.cli.processes import free_udp_base
from fleet.link import default_fleet
from fleet.params import FlightTolerances
from fleet.safety import gate_plan
from planner.io import Plan, read_plan, write_plan
from planner.params import PlannerParams, SafetyParams

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import QUICK_SIM, sim_for

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = np.array([[0.0, -5.0, 0.0], [20.0, -5.0, 0.0], [40.0, -5.0, 0.0]])


def _config(tmp: Path, base: int, plan: Plan, **flight: float) -> Path:
    cfg = {"fleet": {"vehicles": [{"id": v.id, "url": f"udpin://127.0.0.1:{base + i}",
                                   "system_id": i + 1} for i, v in enumerate(plan.vehicles)]},
           "flight": {"connect_timeout_s": 15.0, **flight},
           "missions_dir": str(tmp / "missions")}
    path = tmp / "fleet.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def _fly(tmp: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "daemon.cli", "fly", *args], cwd=tmp,
                          capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})


def test_fly_refuses_uav2_one_metre_beside_uav1_and_nothing_arms(tmp_path: Path) -> None:
    plan = beside(squares_plan(LAUNCH))
    path = write_plan(plan, tmp_path / "beside.json")
    base = free_udp_base(3)
    cfg = _config(tmp_path, base, plan)
    with sim_for(plan, base, params=QUICK_SIM) as sim:
        proc = _fly(tmp_path, str(path), "-c", str(cfg))
        heard = [sim.vehicle(i + 1).link.received for i in range(3)]
        armed = [sim.vehicle(i + 1).true_state().armed for i in range(3)]
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "not flyable" in proc.stderr and "uav1 and uav2 come 1.00 m apart" in proc.stderr
    assert "d_safe 5 m" in proc.stderr
    assert not (tmp_path / "missions").exists()  # refused before the mission directory
    assert heard == [0, 0, 0] and armed == [False, False, False]  # ... and before connecting


def test_fly_refuses_a_plan_planned_with_a_smaller_d_safe(tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str],
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    write_plan(weak(squares_plan(LAUNCH), 3.0), tmp_path / "weak.json")
    # no config: the built-in defaults are in force (d_safe 5), not the plan's own numbers
    assert main(["fly", "weak.json"]) == 2
    err = capsys.readouterr().err
    assert "planned with d_safe_m = 3 m, below the config's 5 m" in err
    assert not (tmp_path / "missions").exists()


def test_fly_refuses_an_incomplete_plan_unless_accepted(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    plan = short(squares_plan(LAUNCH[:1]))
    path = write_plan(plan, tmp_path / "short.json")
    assert read_plan(path).completion == plan.completion  # the marking is in the file
    cfg = _config(tmp_path, free_udp_base(1), plan, connect_timeout_s=0.5)
    assert main(["fly", str(path), "-c", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert "INCOMPLETE: coverage 44.0% of the 92% target" in err
    assert "--accept-incomplete" in err
    assert not (tmp_path / "missions").exists()
    # accepted: through the gate, on to connecting (no vehicle listens here: connection error)
    proc = _fly(tmp_path, str(path), "-c", str(cfg), "--accept-incomplete")
    assert proc.returncode == 2 and "not flyable" not in proc.stderr, proc.stderr[-2000:]
    (mdir,) = list((tmp_path / "missions").iterdir())
    check = json.loads((mdir / "config.json").read_text())["plan_check"]
    assert check["ok"] and any("accepted by the operator" in n for n in check["notes"])


def test_gate_uses_the_config_in_force_and_the_configured_launch_points() -> None:
    plan = squares_plan(LAUNCH)
    fleet, tol = default_fleet(3), FlightTolerances()
    assert gate_plan(plan, fleet, PlannerParams(), tol).ok
    # a stricter config than the plan's numbers: the plan (d_safe 5) is refused under d_safe 6
    strict = PlannerParams(safety=SafetyParams(d_safe_m=6.0))
    check = gate_plan(plan, fleet, strict, tol)
    assert any("planned with d_safe_m = 5 m, below the config's 6 m" in r for r in check.reasons)
    # configured launch points: the plan's must be within home_tolerance_m of them
    moved = fleet.model_copy(update={"vehicles": [
        v.model_copy(update={"launch_enu_m": tuple(LAUNCH[i] + [0.0, 5.0, 0.0])})
        for i, v in enumerate(fleet.vehicles)]})
    check = gate_plan(plan, moved, PlannerParams(), tol)
    assert sum("launch point is 5.00 m from the configured one" in r
               for r in check.reasons) == 3


def test_gate_checks_the_scene_where_it_is_at_hand() -> None:
    from planner.scene import build_scene

    scene = build_scene("demo")
    plan = squares_plan(np.asarray(scene.default_launch_enu_m)[:1])
    plan.scene_name = "demo"
    check = gate_plan(plan, default_fleet(1), PlannerParams(), FlightTolerances())
    assert any("has changed since the plan was made" in r for r in check.reasons)  # sha256
    # the right sha256, but uav1 flies 1 to 2 m from a building's wall: the clearance refuses it
    lo, hi = scene.buildings_mesh.split(only_watertight=False)[0].bounds
    near = np.array([hi[0] + 1.0, (lo[1] + hi[1]) / 2, 0.0])
    plan = squares_plan(near[None, :], side_m=1.0)
    plan.scene_name, plan.scene_sha256 = "demo", scene.sha256
    check = gate_plan(plan, default_fleet(1), PlannerParams(), FlightTolerances())
    assert "scene sha256, clearance from the mesh" in check.checked
    assert any("from the mesh" in r and "d_clear 3 m" in r for r in check.reasons), check.reasons
    # a scene not at hand: reported, not silently passed
    plan.scene_name = "elsewhere"
    check = gate_plan(plan, default_fleet(1), PlannerParams(), FlightTolerances())
    assert any("clearance from the mesh and the scene sha256 not checked" in n
               for n in check.notes)
