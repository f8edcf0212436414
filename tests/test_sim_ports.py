"""The simulated-fleet tests' UDP ports stay off every port a PX4 SITL instance uses.

A CI run flew tests/test_fly_px4.py on PX4 SITL instances 20-22 beside the simulated-fleet
tests; PX4 instance k sends its SIH-display MAVLink link to 127.0.0.1:19410 + k, which was inside
the range tests/sim_helpers.free_base_port handed out (15540-29000). A simulated-fleet test whose
ground ports were 19430-19432 heard those three autopilots (system ids 1-3, as its simulated
vehicles') and MAVSDK sent them its mission's commands: PX4 uav1 left OFFBOARD for TAKEOFF
during an abort. Reproduced on PX4 SIH (instances 30-32, a simulated-fleet loop on 19440-19442):
the foreign ground's preflight saw the real PX4s "already armed", then its mission armed, took
off and landed them (its commands in PX4's ULog), and the PX4 scenario reported "switched out of
offboard to LAND". No bind check can see a port PX4 only sends to, so the range is disjoint.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from px4_helpers import (
    WORKER_INSTANCE_STRIDE,
    px4_api_port_base,
    px4_instance_base,
    px4_sitl_fixed_ports,
)
from sim_helpers import (
    HELD_DRAWS_PER_PROCESS,
    SIM_PORT_RANGE,
    _ports_bindable,
    _ports_free,
    free_base_port,
    reserve_ports,
    udp_ports_bound,
)

from daemon.cli.processes import UDP_RANGE

#: PX4 SITL instance numbers the suite, the benches and developers use (0-9 standard, 20-23 the
#: suite, 30-59 benches and helpers), with room
PX4_INSTANCES = range(100)


def test_the_sim_range_holds_no_port_of_any_px4_sitl_instance() -> None:
    lo, hi = SIM_PORT_RANGE
    px4 = set().union(*(px4_sitl_fixed_ports(k) for k in PX4_INSTANCES))
    assert not [p for p in px4 if lo <= p < hi]
    assert hi <= UDP_RANGE[0]  # and below the daemon's simulated vehicles
    # the old range held PX4 instance 20's SIH-display port: the CI failure
    assert 19430 in px4_sitl_fixed_ports(20)


def test_free_base_ports_stay_in_the_range_and_wrap_around() -> None:
    lo, hi = SIM_PORT_RANGE
    seen = set()
    for n in (1, 3, 41):
        for _ in range(1000):  # more than the range holds at one offset: the walk wraps
            base = free_base_port(n)
            assert lo <= base and base + n <= hi, (n, base)
            seen.add(base)
    assert len(seen) > 100


#: a child process's reservation: exit status 0 when it got the ports, 1 when refused
_RESERVE_CHILD = ("import sys; from pathlib import Path; from sim_helpers import reserve_ports; "
                  "sys.exit(0 if reserve_ports(int(sys.argv[2]), int(sys.argv[3]), "
                  "Path(sys.argv[1])) else 1)")


def test_a_port_reserved_by_one_process_is_refused_to_another(tmp_path: Path) -> None:
    """Two xdist workers cannot draw the same simulated-fleet ports: the ports nobody binds
    until the fly process connects are reserved across processes (sim_helpers.reserve_ports)."""
    here = Path(__file__).resolve().parent
    env = {**os.environ, "PYTHONPATH": os.pathsep.join((str(here), str(here.parent)))}

    def child(base: int, n: int) -> int:
        return subprocess.run([sys.executable, "-c", _RESERVE_CHILD, str(tmp_path), str(base),
                               str(n)], env=env, check=False).returncode

    base = SIM_PORT_RANGE[0] + 7
    assert reserve_ports(base, 3, tmp_path)
    assert reserve_ports(base, 3, tmp_path)  # this process's own ports stay its own
    assert child(base + 2, 3) == 1  # overlaps the last port held here
    assert child(base + 3, 3) == 0  # beside them: free, and released when the child exits
    assert child(base + 3, 3) == 0
    # a process holds only its last draws: older ones go back (the range does not fill up)
    for k in range(1, HELD_DRAWS_PER_PROCESS):
        assert reserve_ports(base + 10 * k, 3, tmp_path)
    assert child(base, 3) == 1  # the first draw is still among the last ones held
    assert reserve_ports(base + 10 * HELD_DRAWS_PER_PROCESS, 3, tmp_path)
    assert child(base, 3) == 0  # now released


def test_a_port_held_on_the_wildcard_address_is_not_free() -> None:
    base = free_base_port(1)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind(("0.0.0.0", base))  # as PX4 binds its links
        assert not _ports_free(base, 1)
    finally:
        s.close()
    assert _ports_free(base, 1)


@pytest.fixture
def held() -> Iterator[list[socket.socket]]:
    """Sockets a test binds, closed after it."""
    socks: list[socket.socket] = []
    yield socks
    for s in socks:
        s.close()


def _bind(socks: list[socket.socket], family: int, addr: str, port: int) -> None:
    s = socket.socket(family, socket.SOCK_DGRAM)
    socks.append(s)
    s.bind((addr, port))


@pytest.mark.skipif(udp_ports_bound() is None, reason="no /proc/net/udp")
@pytest.mark.parametrize("family, addr", [(socket.AF_INET, "127.0.0.1"),
                                          (socket.AF_INET, "0.0.0.0"),
                                          (socket.AF_INET6, "::"), (socket.AF_INET6, "::1")])
def test_proc_net_udp_sees_a_port_bound_on_any_address(held: list[socket.socket], family: int,
                                                       addr: str) -> None:
    """What the probe reads instead of binding: a port bound on loopback, on the wildcard
    address (as PX4 binds its links) or on IPv6 is not free, and free again once closed."""
    base = free_base_port(3)
    _bind(held, family, addr, base + 1)
    bound = udp_ports_bound()
    assert bound is not None and base + 1 in bound
    assert not _ports_free(base, 3)
    assert _ports_free(base, 1) and _ports_free(base + 2, 1)
    held.pop().close()
    assert _ports_free(base, 3)


def test_without_proc_the_probe_binds(held: list[socket.socket], tmp_path: Path) -> None:
    missing = (tmp_path / "udp", tmp_path / "udp6")
    assert udp_ports_bound(missing) is None
    base = free_base_port(2)
    assert _ports_free(base, 2, missing)
    _bind(held, socket.AF_INET, "0.0.0.0", base)
    assert not _ports_free(base, 2, missing) and not _ports_bindable(base, 1)


def test_a_proc_table_is_read_as_the_kernel_writes_it(tmp_path: Path) -> None:
    """Columns of /proc/net/udp and udp6 (local_address hex IP:port), header line skipped."""
    (tmp_path / "udp").write_text(
        "   sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid\n"
        "  12: 0100007F:5E1A 00000000:0000 07 00000000:00000000 00:00000000 00000000  1000\n"
        "  13: 00000000:4AF2 00000000:0000 07 00000000:00000000 00:00000000 00000000     0\n")
    (tmp_path / "udp6").write_text(
        "  sl  local_address                         remote_address\n"
        "   4: 00000000000000000000000000000000:38E5 00000000000000000000000000000000:0000\n")
    assert udp_ports_bound((tmp_path / "udp", tmp_path / "udp6")) == {0x5E1A, 0x4AF2, 0x38E5}


def _rig_instances(worker: int, monkeypatch: pytest.MonkeyPatch) -> tuple[set[int], set[int]]:
    """The PX4 instance numbers and API-side ports the px4 modules of xdist worker ``worker``
    use (test_fly_px4: 3 from base 20, API base..+5 and +40..+42; test_sim_fidelity_px4: 1
    from 5 + 3, ports from the simulated-fleet range)."""
    monkeypatch.setenv("PYTEST_XDIST_WORKER", f"gw{worker}")
    fly, port = px4_instance_base(20), px4_api_port_base(14760)
    fidelity = px4_instance_base(5, offset=3)
    instances = {*range(fly, fly + 3), fidelity}
    ports = {*range(port, port + 6), *range(port + 40, port + 43)}
    return instances, ports


@pytest.mark.parametrize("env", [{}, {"RECONFLEET_PX4_INSTANCE_BASE": "30",
                                      "RECONFLEET_PX4_API_PORT_BASE": "14860"}])
def test_xdist_workers_take_disjoint_px4_instances_and_ports(
        monkeypatch: pytest.MonkeyPatch, env: dict[str, str]) -> None:
    """``pytest -m px4 -n 4`` without ``--dist loadgroup``: every worker may boot its own rig;
    no two share an instance number (PX4's lock files) or a port, and no rig's API port is a
    fixed port of any worker's PX4 instance."""
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    monkeypatch.delenv("PYTEST_XDIST_WORKER", raising=False)
    assert px4_instance_base(20) == int(env.get("RECONFLEET_PX4_INSTANCE_BASE", 20))
    workers = [_rig_instances(w, monkeypatch) for w in range(4)]
    all_instances = set().union(*(i for i, _ in workers))
    for a in range(4):
        for b in range(a + 1, 4):
            assert not workers[a][0] & workers[b][0] and not workers[a][1] & workers[b][1]
        fixed = set().union(*(px4_sitl_fixed_ports(k) for k in all_instances))
        assert not workers[a][1] & fixed, (a, sorted(workers[a][1] & fixed))
    assert workers[1][0] == {k + WORKER_INSTANCE_STRIDE for k in workers[0][0]}
