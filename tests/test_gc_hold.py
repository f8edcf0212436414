"""planner.mission.gc_hold.FrozenBefore: the objects that exist on entry are frozen for the
collector until the last overlapping holder exits, also when the body raises."""

from __future__ import annotations

import gc
import threading
import weakref

import pytest

from planner.mission import FrozenBefore


class _Cycle:
    def __init__(self) -> None:
        self.me = self


def test_frozen_inside_unfrozen_after_and_counted(monkeypatch: pytest.MonkeyPatch) -> None:
    # the calls are counted, not the frozen objects: a frozen object that dies leaves the
    # permanent generation, so gc.get_freeze_count() can fall while frozen (seen in CI)
    calls: list[str] = []
    freeze, unfreeze = gc.freeze, gc.unfreeze
    monkeypatch.setattr(gc, "freeze", lambda: (calls.append("freeze"), freeze())[1])
    monkeypatch.setattr(gc, "unfreeze", lambda: (calls.append("unfreeze"), unfreeze())[1])
    assert gc.get_freeze_count() == 0
    with FrozenBefore():
        assert calls == ["freeze"] and gc.get_freeze_count() > 0
        with FrozenBefore():  # an overlapping holder: no second freeze, no early unfreeze
            assert calls == ["freeze"]
        assert calls == ["freeze"] and gc.get_freeze_count() > 0
    assert calls == ["freeze", "unfreeze"] and gc.get_freeze_count() == 0


def test_unfrozen_after_an_error_and_the_frozen_garbage_collected_after() -> None:
    c = _Cycle()
    alive = threading.Event()
    ref = weakref.ref(c, lambda _: alive.set())
    with pytest.raises(RuntimeError), FrozenBefore():
        del c
        gc.collect()
        assert ref() is not None  # frozen: not collected while held
        raise RuntimeError("boom")
    assert gc.get_freeze_count() == 0
    gc.collect()
    assert ref() is None and alive.is_set()
