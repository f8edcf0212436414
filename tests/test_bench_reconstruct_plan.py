"""bench/bench_reconstruct.py's plan options: ours' plan made with a preset and overrides
(``--ours-preset`` / ``--ours-set`` / ``--ours-tag``) is the CLI's plan with those parameters, and a
cached plan made with other values is refused."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

from daemon.config import load_config
from planner.presets import PRESETS, with_preset

BENCH = Path(__file__).resolve().parents[1] / "bench" / "bench_reconstruct.py"


def _bench():
    spec = importlib.util.spec_from_file_location("bench_reconstruct_under_test", BENCH)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def _write_plan(path: Path, params) -> None:
    path.write_text(json.dumps({"params": params.model_dump(mode="json")}))


def test_ours_command_carries_preset_and_overrides(tmp_path: Path) -> None:
    b = _bench()
    opts = b.PlanOptions("photo-economy", b.parse_sets(["recon.group_stop=true"]), "econ-gs")
    path = tmp_path / f"town_{opts.label('ours')}.json"
    cmd = b.plan_command("town", "ours", path, opts)
    assert path.name == "town_ours-econ-gs.json"
    assert cmd[cmd.index("--preset") + 1] == "photo-economy"
    cfg = Path(cmd[cmd.index("-c") + 1])
    # the CLI's own path from config + preset to the planner's parameters
    params = with_preset(load_config(cfg).planner, "photo-economy")
    assert params.recon.group_stop is True
    for model, fields in PRESETS["photo-economy"].items():
        for fld, val in fields.items():
            assert getattr(getattr(params, model), fld) == val
    _write_plan(path, params)
    b.check_plan_params(path, "ours", opts)  # made with these values: accepted
    with pytest.raises(ValueError, match=r"recon\.group_stop"):
        b.check_plan_params(path, "ours", b.PlanOptions(
            "photo-economy", b.parse_sets(["recon.group_stop=false"]), "econ"))


def test_default_plan_refused_for_a_preset_tag(tmp_path: Path) -> None:
    b = _bench()
    path = tmp_path / "demo_ours-econ.json"
    _write_plan(path, load_config(None).planner)
    with pytest.raises(ValueError, match=r"prune_split_pass|target_fraction|reaim|energy|time"):
        b.check_plan_params(path, "ours", b.PlanOptions("photo-economy", tag="econ"))
    b.check_plan_params(path, "ours", b.PlanOptions())  # the default asks for nothing


def test_baselines_and_default_keep_their_commands(tmp_path: Path) -> None:
    b = _bench()
    opts = b.PlanOptions("photo-economy", b.parse_sets(["recon.group_stop=true"]), "econ-gs")
    cmd = b.plan_command("demo", "tsp", tmp_path / "demo_tsp.json", opts)
    assert "--preset" not in cmd and "-c" not in cmd and opts.label("tsp") == "tsp"
    cmd = b.plan_command("demo", "ours", tmp_path / "demo_ours.json", b.PlanOptions())
    assert "--preset" not in cmd and "-c" not in cmd
    assert not (tmp_path / "demo_ours.yaml").exists()


def test_options_without_tag_or_overridden_by_the_preset_are_errors() -> None:
    b = _bench()
    with pytest.raises(ValueError, match="tag"):
        b.PlanOptions("photo-economy")
    with pytest.raises(ValueError, match="tag"):
        b.PlanOptions(sets=b.parse_sets(["recon.group_stop=true"]))
    with pytest.raises(ValueError, match=r"recon\.target_fraction"):
        b.PlanOptions("photo-economy", b.parse_sets(["recon.target_fraction=0.9"]), "x")
