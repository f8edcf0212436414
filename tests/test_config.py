"""Config loading: defaults, and errors that name the file and the field."""

from __future__ import annotations

from pathlib import Path

import pytest

from daemon.config import load_config
from daemon.errors import ConfigError
from fleet.link import FleetConfig, VehicleConfig, default_fleet
from planner.params import PlannerParams


def test_defaults_and_empty_file(tmp_path: Path) -> None:
    f = tmp_path / "empty.yaml"
    f.write_text("")
    cfg = load_config(f)
    assert cfg == load_config(None)
    assert len(cfg.fleet.vehicles) == 3
    assert cfg.planner.camera.d_max_m == pytest.approx(43.776, abs=0.01)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("planner:\n  safety:\n    d_safe_m: -1\n", "planner.safety.d_safe_m"),
        ("planner:\n  limits:\n    v_xy_mps: 40\n", "planner.limits.v_xy_mps"),
        ("nonsense_key: 1\n", "nonsense_key"),
        ("fleet:\n  vehicles: []\n", "fleet.vehicles"),
        ("- a\n- b\n", "mapping"),
        ("a: [unclosed\n", "not valid YAML"),
    ],
)
def test_errors_name_file_and_field(tmp_path: Path, text: str, needle: str) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_config(f)
    assert str(f) in str(info.value)
    assert needle in str(info.value)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "nope.yaml")


def test_duplicate_system_ids_rejected(tmp_path: Path) -> None:
    f = tmp_path / "dup.yaml"
    f.write_text(
        "fleet:\n  vehicles:\n"
        "    - {id: a, url: 'udpin://127.0.0.1:14540', system_id: 1}\n"
        "    - {id: b, url: 'udpin://127.0.0.1:14541', system_id: 1}\n"
    )
    with pytest.raises(ConfigError, match="duplicate vehicle system_id"):
        load_config(f)


@pytest.mark.parametrize(("a", "b"), [
    ("udpin://127.0.0.1:25001", "udpin://localhost:25001"),
    ("udpin://127.0.0.1:25001", "udpin://127.0.0.1:25001/"),
    ("udpin://127.0.0.1:25001", "UDPIN://127.0.0.1:025001"),
    ("udpin://0.0.0.0:25001", "udpin://127.0.0.1:25001"),
    ("udp://:25001", "udp://0.0.0.0:25001"),
    ("udpin://[::1]:25001", "udpin://::1:25001"),
])
def test_duplicate_endpoints_are_compared_normalised(tmp_path: Path, a: str, b: str) -> None:
    f = tmp_path / "dup.yaml"
    f.write_text("fleet:\n  vehicles:\n"
                 f"    - {{id: a, url: '{a}', system_id: 1}}\n"
                 f"    - {{id: b, url: '{b}', system_id: 2}}\n")
    with pytest.raises(ConfigError, match="duplicate vehicle url"):
        load_config(f)


def test_distinct_endpoints_are_accepted() -> None:
    FleetConfig(vehicles=[
        VehicleConfig(id="a", url="udpin://127.0.0.1:25001", system_id=1),
        VehicleConfig(id="b", url="udpin://127.0.0.1:25002", system_id=2),
        VehicleConfig(id="c", url="udpout://127.0.0.1:25001", system_id=3),
        VehicleConfig(id="d", url="serial:///dev/ttyUSB0:57600", system_id=4),
        VehicleConfig(id="e", url="serial:///dev/ttyUSB1:57600", system_id=5)])


def test_default_fleet_sizes() -> None:
    assert [v.system_id for v in default_fleet(4).vehicles] == [1, 2, 3, 4]
    with pytest.raises(ValueError):
        default_fleet(10)


def test_camera_pitch_set_must_fit_gimbal() -> None:
    with pytest.raises(ValueError, match="outside the gimbal range"):
        PlannerParams.model_validate({"camera": {"pitch_set_deg": [10.0]}})
