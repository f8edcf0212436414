"""Planning results do not depend on machine load (issue 10, part 6), and two smaller defects of
part 8: a mesh over the face limit is refused from its header, a full disk is named.

- the default budget is work (search expansions): the same seed gives the same plan when the
  machine is a thousand times slower (the planner's clock is made to jump 50 s per reading);
- a plan short of its coverage target is marked incomplete in the file, on the console and in
  ``evaluate``, and ``reconfleet plan`` exits 3; ``evaluate`` judges a plan the split pass
  pruned below ``recon.target_fraction`` against the share it keeps (its completion record);
- a 250 MB binary STL (sparse: no disk used) whose header states 5 million faces is refused
  without its body being read; PLY and OFF headers likewise;
- ENOSPC while writing a plan is named, and nothing is left half-written; from the daemon's
  planning worker process it comes back as that reason, not as "the worker process died".
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import json
import os
import re
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
import yaml
from fs_helpers import small_tmpfs
from gate_helpers import squares_plan
from scene_helpers import box_scene

import planner.mission.outer_loop as mission
from daemon.cli import main
from planner.errors import MeshError, PlanFileError
from planner.io import plan_to_json, read_plan, write_plan
from planner.params import GeoOrigin, PlannerParams, SceneLimits
from planner.scene import load_scene, write_scene_mesh

LAUNCH = np.array([[-15.0, -15.0, 0.0], [15.0, -15.0, 0.0]])
BUDGET = 15  # short of the target with either hop model (turn: 51 %, cruise: 33 %)


def _tiny() -> Any:
    return box_scene(18.0, (((0.0, 0.0), (8.0, 8.0, 8.0)),))


def _params(**search: Any) -> PlannerParams:
    """Defaults with a short particle swarm (test time) and these search parameters."""
    p = PlannerParams()
    return p.model_copy(update={"search": p.search.model_copy(update=search),
                                "allocation": p.allocation.model_copy(update={"iterations": 30})})


def _without_time(plan: Any) -> dict[str, Any]:
    d = json.loads(plan_to_json(plan))
    d["metrics"].pop("planning_time_s")
    return d


def test_same_seed_same_plan_on_a_slow_machine(monkeypatch: pytest.MonkeyPatch) -> None:
    params = _params(max_expansions_total=BUDGET)
    assert PlannerParams().search.max_wall_s is None  # no wall-time cap by default
    a = mission.plan_mission(_tiny(), params, 2, LAUNCH, 5)
    assert a.completion is not None and not a.completion.complete
    assert a.completion.reason == f"planning work budget ({BUDGET} expansions)"
    assert BUDGET <= a.metrics["expansions"] < BUDGET + params.search.max_expansions
    clock = {"t": 0.0}

    def slow() -> float:  # every reading of the planner's clock: 50 s later
        clock["t"] += 50.0
        return clock["t"]

    monkeypatch.setattr(mission, "time", SimpleNamespace(monotonic=slow))
    b = mission.plan_mission(_tiny(), params, 2, LAUNCH, 5)
    assert b.metrics["planning_time_s"] >= 50.0  # it did see a slow machine
    assert _without_time(a) == _without_time(b)


def test_plan_exits_3_and_says_so_when_short_of_the_coverage_target(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mesh = write_scene_mesh(_tiny(), tmp_path / "boxes.ply")
    cfg = {"scene": {"source": str(mesh)},
           "fleet": {"vehicles": [{"id": f"uav{i + 1}", "url": f"udpin://127.0.0.1:{15600 + i}",
                                   "system_id": i + 1, "launch_enu_m": LAUNCH[i].tolist()}
                                  for i in range(2)]},
           "planner": {"search": {"max_expansions_total": BUDGET},
                       "allocation": {"iterations": 30}}}
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(cfg))
    out = tmp_path / "short.json"
    assert main(["plan", "-c", str(tmp_path / "c.yaml"), "-o", str(out), "--quiet"]) == 3
    err = capsys.readouterr().err
    assert "plan INCOMPLETE: coverage" in err and "--accept-incomplete" in err
    plan = read_plan(out)  # written, valid, marked
    raw = json.loads(out.read_text())["completion"]
    assert raw["complete"] is False and raw["target"] == 0.92
    assert raw["reason"] == f"planning work budget ({BUDGET} expansions)"
    assert plan.completion is not None and plan.completion.coverage == raw["coverage"] < 0.92
    assert main(["evaluate", str(out)]) == 0  # valid, but says it is incomplete
    text = capsys.readouterr().out
    assert re.search(r"^complete\s+False", text, re.M) and "plan file: INCOMPLETE" in text
    assert main(["evaluate", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["completion"]["complete"] is False


def test_older_plan_files_still_read(tmp_path: Path) -> None:
    plan = squares_plan(LAUNCH)
    d = json.loads(plan_to_json(plan))
    del d["completion"]
    d["metrics"] = {"coverage": 0.5, "stop_reason": "planning wall-time budget"}
    (tmp_path / "old.json").write_text(json.dumps(d))
    old = read_plan(tmp_path / "old.json")
    assert old.completion is None
    status = old.completion_status()  # derived from the planner's metrics
    assert status is not None and not status.complete and status.target == 0.92
    d["completion"] = {"complete": "yes", "coverage": 0.5, "target": 0.92, "reason": "x"}
    (tmp_path / "bad.json").write_text(json.dumps(d))
    with pytest.raises(PlanFileError, match=r"bad\.json: completion\.complete"):
        read_plan(tmp_path / "bad.json")


def test_mesh_headers_over_the_face_limit_are_refused_unread(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import planner.scene.mesh_io as mesh_io

    def no_body(*_: Any, **__: Any) -> Any:
        raise AssertionError("the body was read")

    monkeypatch.setattr(Path, "read_bytes", no_body)
    monkeypatch.setattr(mesh_io.trimesh, "load", no_body)
    n = 5_000_000  # 250 MB binary STL, sparse: 84 bytes on disk
    stl = tmp_path / "huge.stl"
    with stl.open("wb") as f:
        f.write(b"\0" * 80 + n.to_bytes(4, "little"))
        f.truncate(84 + 50 * n)
    with pytest.raises(MeshError, match="header states 5000000 faces, more than the limit "
                                        "max_faces = 2000000") as info:
        load_scene(stl, GeoOrigin())
    assert "huge.stl" in str(info.value)
    ply = tmp_path / "big.ply"
    ply.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x"
                    b"\nproperty float y\nproperty float z\nelement face 11\n"
                    b"property list uchar int vertex_indices\nend_header\n")
    with pytest.raises(MeshError, match="header states 11 faces"):
        load_scene(ply, GeoOrigin(), None, SceneLimits(max_faces=10))
    off = tmp_path / "big.off"
    off.write_text("OFF\n# a comment\n3 11 0\n0 0 0\n")
    with pytest.raises(MeshError, match="header states 11 faces"):
        load_scene(off, GeoOrigin(), None, SceneLimits(max_faces=10))


class _FullDisk:
    """A file object whose writes fail as on a full disk (ENOSPC)."""

    def __init__(self, f: Any) -> None:
        self.f = f

    def __enter__(self) -> _FullDisk:
        return self

    def __exit__(self, *exc: object) -> None:
        self.f.close()

    def write(self, _text: str) -> int:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def __getattr__(self, name: str) -> Any:
        return getattr(self.f, name)


def test_enospc_writing_a_plan_is_named_and_nothing_is_half_written(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import planner.atomic as atomic

    path = tmp_path / "p.json"
    write_plan(squares_plan(LAUNCH), path)
    before = path.read_bytes()

    def full_disk(_fd: int, _data: Any) -> int:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(atomic.os, "write", full_disk)  # every write of the plan's bytes fails
    with pytest.raises(PlanFileError, match=r"disk full \(ENOSPC: No space left on device\)"):
        write_plan(squares_plan(LAUNCH[:1]), path)
    assert path.read_bytes() == before  # the old plan is untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.json"]  # no temporary file left


def enospc_worker(req: dict[str, Any]) -> dict[str, Any]:
    """A planning worker that writes a real plan where the request says (a full tmpfs)."""
    write_plan(squares_plan(LAUNCH), req["out_path"])
    return {"path": req["out_path"], "metrics": {}}


def test_enospc_in_the_daemons_planning_worker_is_named(tmp_path: Path) -> None:
    from daemon.service import PlanningFailed, PlanningWorker, PlanRequest

    with small_tmpfs(tmp_path / "full", "4k") as full:
        with contextlib.suppress(OSError), (full / "filler").open("wb") as f:
            f.write(b"x" * 8192)  # fill the 4 kB tmpfs
        worker = PlanningWorker("test_plan_budget:enospc_worker")
        req = PlanRequest("r1", "squares", None, None, {}, 2, None, 0, str(full / "plan.json"))
        try:
            with pytest.raises(PlanningFailed) as info:
                asyncio.run(worker.plan(req, lambda _p: None, 120.0))
        finally:
            worker.kill()
        assert "ENOSPC" in str(info.value) and "process died" not in str(info.value)
        assert sorted(p.name for p in full.iterdir()) == ["filler"]  # nothing half-written


def test_evaluate_judges_a_split_pass_plan_against_the_share_it_keeps(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A plan flown to recon.target_fraction and pruned by the split pass to a lower
    prune_split_target (as --preset photo-economy does: 95 %, then 92 %) is complete against
    the share it keeps: ``evaluate`` says so as the plan file does (it compared the coverage
    with target_fraction and called such a plan incomplete)."""
    mesh = write_scene_mesh(_tiny(), tmp_path / "boxes.ply")
    cfg = {"scene": {"source": str(mesh)},
           "fleet": {"vehicles": [{"id": f"uav{i + 1}", "url": f"udpin://127.0.0.1:{15600 + i}",
                                   "system_id": i + 1, "launch_enu_m": LAUNCH[i].tolist()}
                                  for i in range(2)]},
           "planner": {"search": {"prune_split_pass": True, "prune_split_target": 0.5},
                       "allocation": {"iterations": 30}}}
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(cfg))
    out = tmp_path / "split.json"
    assert main(["plan", "-c", str(tmp_path / "c.yaml"), "-o", str(out), "--quiet"]) == 0
    capsys.readouterr()
    raw = json.loads(out.read_text())["completion"]
    assert raw["complete"] is True and raw["target"] == 0.5
    assert main(["evaluate", str(out), "--json"]) == 0
    done = json.loads(capsys.readouterr().out)["completion"]
    assert done["target"] == 0.5 and done["coverage"] < PlannerParams().recon.target_fraction
    assert done["complete"] is True
