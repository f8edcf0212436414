"""Which unfinished mission a restarted daemon continues in SWAP (daemon.service.swap_recovery.
in_swap): the last recorded state SWAP, or the return of sortie k with the sortie record already
written for sortie k + 1 (the fleet reached SWAP; its state.json write had not landed). Real
files, read the way the daemon reads them (daemon.service.persistence.unfinished_missions)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from daemon.service import in_swap, unfinished_missions


def _mission(root: Path, state: dict, next_sortie: int | None) -> dict:
    d = root / "20261224T150508Z-test"
    d.mkdir(parents=True)
    (d / "state.json").write_text(json.dumps({"mission_time_s": 17.6, "run": 1, **state}))
    if next_sortie is not None:
        (d / "sorties.json").write_text(json.dumps({
            "schema": "reconfleet.sorties/1", "next_sortie": next_sortie, "sorties": 3,
            "mission_clock_s": 17.6, "captures_recorded": 4, "figures": []}))
    (u,) = unfinished_missions(root)
    return u


@pytest.mark.parametrize(("state", "next_sortie", "expected"), [
    ({"state": "swap", "sortie": 1}, 2, True),
    ({"state": "swap"}, None, True),  # prepare_swap_recovery names the missing record
    ({"state": "returning", "sortie": 1}, 2, True),  # SWAP reached, its state.json not yet
    ({"state": "returning", "sortie": 2}, 2, False),  # sortie 2's own return: in the air
    ({"state": "returning", "sortie": 1}, None, False),  # landing, no record yet
    ({"state": "returning"}, 2, False),  # no sortie recorded (older file): not guessed
    ({"state": "returning", "sortie": True}, 2, False),
    ({"state": "executing", "sortie": 1}, 2, False),
    ({"state": "takeoff", "sortie": 2}, 2, False),
    ({"state": "recovering", "sortie": 1}, 2, False),
])
def test_in_swap_from_the_records(tmp_path: Path, state: dict, next_sortie: int | None,
                                  expected: bool) -> None:
    assert in_swap(_mission(tmp_path, state, next_sortie)) is expected


def test_a_broken_sortie_record_is_not_taken_for_swap(tmp_path: Path) -> None:
    u = _mission(tmp_path, {"state": "returning", "sortie": 1}, None)
    (Path(u["path"]) / "sorties.json").write_text("{not json")
    assert in_swap(u) is False
