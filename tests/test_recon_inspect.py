"""``reconfleet inspect``: figures, JSON and the RLM picture on the demo scene."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from daemon.cli import main


def test_inspect_demo_json_and_png(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "rlm.png"
    assert main(["inspect", "demo", "--json", "--png", str(png)]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["scene"]["name"] == "demo"
    assert rep["scene"]["faces"] > 0
    assert rep["samples"]["count"] > 1000
    assert rep["candidates"]["count"] > 100
    assert rep["camera"]["d_max_m"] == pytest.approx(43.776, abs=1e-3)
    assert rep["coverage"]["n_views"] == 0 and rep["coverage"]["coverage_fraction"] == 0.0
    tasks = rep["tasks"]
    assert 1 <= len(tasks) <= rep["n_tasks_rule"] == 7  # demo is a small scene
    xy = np.array([[t["x_m"], t["y_m"]] for t in tasks])
    d = np.linalg.norm(xy[:, None] - xy[None], axis=2) + np.eye(len(xy)) * 1e9
    assert d.min() > rep["camera"]["d_max_m"]
    losses = [t["loss"] for t in tasks]
    assert losses == sorted(losses, reverse=True) and losses[0] == pytest.approx(
        rep["rlm"]["max"], rel=1e-6)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_inspect_text_and_errors(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["inspect", "nosuchscene"]) == 2
    assert "unknown scene" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("planner: {rlm: {r0_m: -1}}\n")
    assert main(["inspect", "demo", "-c", str(bad)]) == 2
    assert "r0_m" in capsys.readouterr().err
    assert main(["inspect", "demo", "--png", str(tmp_path / "no" / "x.png")]) == 2
    assert "no directory" in capsys.readouterr().err
