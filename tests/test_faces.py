"""The subpackages' public faces are what deploy/faces.py writes (``bash deploy/dev.sh faces``).

The tool runs in check mode on this tree (it changes nothing); a stale face fails the test with
the files the tool would rewrite. A small tree of its own shows the check can fail and that a
run repairs what it found.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TOOL = ROOT / "deploy" / "faces.py"
RUN_GUARD_S = 300.0  # a hang guard for one run of the tool (a few seconds of CPU)


def _faces(root: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(TOOL), str(root), *args], capture_output=True,
                          text=True, timeout=RUN_GUARD_S, check=False)


def test_the_faces_are_what_the_tool_writes() -> None:
    r = _faces(ROOT, "--check")
    assert r.returncode == 0, f"stale faces: run `bash deploy/dev.sh faces`\n{r.stdout}{r.stderr}"
    assert "would change 0 files" in r.stdout


def test_the_check_finds_a_stale_face_and_a_run_rewrites_it(tmp_path: Path) -> None:
    sub = tmp_path / "planner" / "shapes"
    sub.mkdir(parents=True)
    (tmp_path / "planner" / "__init__.py").write_text('"""planner."""\n')
    (sub / "__init__.py").write_text('"""Shapes."""\n')
    (sub / "square.py").write_text('"""A square."""\n\n\ndef area_m2(side_m: float) -> float:\n'
                                   '    return side_m * side_m\n')
    r = _faces(tmp_path, "--check")
    assert r.returncode == 1 and "planner/shapes/__init__.py" in r.stdout, r.stdout
    assert (sub / "__init__.py").read_text() == '"""Shapes."""\n'  # check mode wrote nothing
    r = _faces(tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    face = (sub / "__init__.py").read_text()
    assert '"area_m2": "planner.shapes.square"' in face and "deploy/faces.py" in face
    assert _faces(tmp_path, "--check").returncode == 0  # idempotent
