"""`reconfleet fly` argument and input errors: one clear line, exit 2, nothing written."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import yaml

from daemon.cli import main
from planner.io import write_plan

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import synthetic_plan


def test_missing_plan_file(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                           monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["fly", str(tmp_path / "nope.json")]) == 2
    err = capsys.readouterr().err
    assert "nope.json" in err and err.count("\n") == 1
    assert not (tmp_path / "missions").exists()


def test_plan_and_fleet_mismatch(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                 monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    write_plan(synthetic_plan(3), tmp_path / "p.json")
    cfg = {"fleet": {"vehicles": [{"id": "a", "url": "udpin://127.0.0.1:15290",
                                   "system_id": 1}, {"id": "b", "url":
                                   "udpin://127.0.0.1:15291", "system_id": 2}]}}
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(cfg))
    assert main(["fly", "p.json", "-c", "c.yaml"]) == 2
    err = capsys.readouterr().err
    assert "3 vehicles" in err and "2" in err
    assert not (tmp_path / "missions").exists()


def test_bad_config_value(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                          monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    write_plan(synthetic_plan(1), tmp_path / "p.json")
    (tmp_path / "c.yaml").write_text("flight:\n  setpoint_rate_hz: 500\n")
    assert main(["fly", "p.json", "-c", "c.yaml"]) == 2
    assert "setpoint_rate_hz" in capsys.readouterr().err


def test_the_plan_recorded_is_the_plan_read_and_checked_not_the_file_as_it_is_later(
        tmp_path: Path) -> None:
    """``reconfleet fly`` reads the plan once: the file replaced after it was read and checked
    (someone else's edit) does not reach the mission directory; its plan.json is the plan
    flown. It copied the file again when it made the directory."""
    import json

    from daemon.cli.fly import open_mission_dir
    from planner.io import read_plan

    path = tmp_path / "plan.json"
    write_plan(synthetic_plan(2), path)
    plan = read_plan(path)  # read and checked (fly's run), then the file is replaced:
    other = synthetic_plan(2, spacing_m=35.0)
    write_plan(other, path)
    rec = open_mission_dir(tmp_path / "missions", plan, str(path), {"config": {}})
    kept = json.loads((rec.dir / "plan.json").read_text())
    rec.close()
    flown = [[float(x) for x in v.launch_enu] for v in plan.vehicles]
    assert [v["launch"] for v in kept["vehicles"]] == flown, kept["vehicles"]
    assert flown != [[float(x) for x in v.launch_enu] for v in other.vehicles]
    assert read_plan(rec.dir / "plan.json").vehicles[1].launch_enu.tolist() == flown[1]
