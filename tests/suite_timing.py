"""Opt-in pytest plugin: per-test wall and CPU seconds of the worker, for bench/bench_suite.py.

Enabled by ``RECONFLEET_SUITE_TIMING=DIR`` (tests/conftest.py registers it): each process
(the xdist controller and every worker) writes ``DIR/<worker id>.json`` at the end of its
session. A test's figures span its whole run protocol (setup, call, teardown: a module
fixture's cost lands on the test that builds or tears it down). CPU is
``resource.getrusage`` user + system time, ``RUSAGE_SELF`` (the worker and its threads) and
``RUSAGE_CHILDREN`` (the child processes it has waited for: daemons, CLI runs) apart, so a
shared, loaded machine barely moves it, unlike wall time.

File layout: ``{"worker": str, "start_unix_s": float, "end_unix_s": float,
"session_cpu_self_s": float, "session_cpu_children_s": float, "tests": [{"nodeid": str,
"group": str, "start_unix_s": float, "wall_s": float, "cpu_self_s": float,
"cpu_children_s": float}, ...]}``.
"""

from __future__ import annotations

import json
import os
import resource
import time
from collections.abc import Generator
from pathlib import Path
from typing import Any

import pytest

#: the environment variable naming the output folder
ENV = "RECONFLEET_SUITE_TIMING"


def _cpu_s(who: int) -> float:
    ru = resource.getrusage(who)
    return ru.ru_utime + ru.ru_stime


def _group(item: pytest.Item) -> str:
    m = item.get_closest_marker("xdist_group")
    if m is not None and m.args:
        return str(m.args[0])
    return item.nodeid  # a unit of its own (the SPLIT files)


class SuiteTiming:
    """Collects one record per test and writes them at session end."""

    def __init__(self, out_dir: Path, worker: str) -> None:
        self.out_dir = out_dir
        self.worker = worker
        self.records: list[dict[str, Any]] = []
        self.start_unix_s = time.time()
        self.cpu0_self_s = _cpu_s(resource.RUSAGE_SELF)
        self.cpu0_children_s = _cpu_s(resource.RUSAGE_CHILDREN)

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_protocol(self, item: pytest.Item,
                                nextitem: pytest.Item | None) -> Generator[None, None, None]:
        t0_unix, w0 = time.time(), time.perf_counter()
        s0, c0 = _cpu_s(resource.RUSAGE_SELF), _cpu_s(resource.RUSAGE_CHILDREN)
        yield
        self.records.append({
            "nodeid": item.nodeid, "group": _group(item), "start_unix_s": t0_unix,
            "wall_s": time.perf_counter() - w0,
            "cpu_self_s": _cpu_s(resource.RUSAGE_SELF) - s0,
            "cpu_children_s": _cpu_s(resource.RUSAGE_CHILDREN) - c0,
        })

    def pytest_sessionfinish(self, session: pytest.Session) -> None:
        self.out_dir.mkdir(parents=True, exist_ok=True)
        doc = {
            "worker": self.worker, "start_unix_s": self.start_unix_s, "end_unix_s": time.time(),
            "session_cpu_self_s": _cpu_s(resource.RUSAGE_SELF) - self.cpu0_self_s,
            "session_cpu_children_s": _cpu_s(resource.RUSAGE_CHILDREN) - self.cpu0_children_s,
            "tests": self.records,
        }
        (self.out_dir / f"{self.worker}.json").write_text(json.dumps(doc, indent=1))


def register(config: pytest.Config) -> None:
    """Register the plugin when ``RECONFLEET_SUITE_TIMING`` names a folder."""
    out = os.environ.get(ENV)
    if out:
        worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
        config.pluginmanager.register(SuiteTiming(Path(out), worker), "reconfleet_suite_timing")
