"""``reconfleet scene NAME -o FILE``."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from daemon.cli import COMMAND_MODULES, COMMANDS, build_parser, main
from planner.params import GeoOrigin, SceneLimits
from planner.scene import build_scene, load_scene


def test_writes_scene(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "town.obj"
    assert main(["scene", "town", "-o", str(out)]) == 0
    assert "wrote town" in capsys.readouterr().out
    s = load_scene(out, GeoOrigin(), None, SceneLimits())
    ref = build_scene("town")
    assert np.allclose(s.bounds_m, ref.bounds_m, atol=1e-4)
    assert s.mesh.area == pytest.approx(ref.mesh.area, rel=1e-6)


def test_unknown_name_lists_names(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "x.ply"
    assert main(["scene", "nosuch", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "unknown scene 'nosuch'" in err and "demo, school, town, castle" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_bad_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scene", "demo", "-o", str(tmp_path / "demo.xyz")]) == 2
    assert "cannot write format '.xyz'" in capsys.readouterr().err
    assert main(["scene", "demo"]) == 2
    assert "-o FILE" in capsys.readouterr().err


def test_list(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scene", "--list"]) == 0
    out = capsys.readouterr().out
    for name in ("demo", "school", "town", "castle"):
        assert name in out


def test_console_script(tmp_path: Path) -> None:
    assert "daemon.cli.inspect_cmd" in COMMAND_MODULES
    out = tmp_path / "castle.glb"
    r = subprocess.run([sys.executable, "-m", "daemon.cli", "scene", "castle", "-o", str(out)],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path,
                       env={"PYTHONPATH": str(Path(__file__).resolve().parents[1]),
                            "PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stderr
    assert out.stat().st_size > 1000


def _subcommands(parser: argparse.ArgumentParser) -> set[str]:
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return set(sub.choices)


def test_each_command_imports_only_its_module() -> None:
    """``main`` registers only the named command's module: the map must name every
    subcommand, and each module must register exactly the commands mapped to it."""
    assert _subcommands(build_parser()) == set(COMMANDS)
    for name in COMMAND_MODULES:
        mine = {c for c, m in COMMANDS.items() if m == name}
        assert _subcommands(build_parser(next(iter(mine)))) == mine, name
    # ``reconfleet cmd`` (a ground-station tool) loads neither the planner's mesh and
    # optimisation libraries nor matplotlib
    code = ("import sys, contextlib\nfrom daemon.cli import main\n"
            "with contextlib.suppress(SystemExit):\n    main(['cmd', '--help'])\n"
            "print(sorted({m.split('.')[0] for m in sys.modules} & "
            "{'trimesh', 'matplotlib', 'scipy'}))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120, env={"PYTHONPATH": str(Path(__file__).resolve().parents[1]),
                                         "PATH": "/usr/bin:/bin"})
    assert "reconfleet cmd" in r.stdout and r.stdout.splitlines()[-1] == "[]", \
        r.stdout[-500:] + r.stderr[-2000:]
