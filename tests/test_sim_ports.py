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

import socket
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from px4_helpers import px4_sitl_fixed_ports
from sim_helpers import SIM_PORT_RANGE, _ports_free, free_base_port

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


def test_a_port_held_on_the_wildcard_address_is_not_free() -> None:
    base = free_base_port(1)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind(("0.0.0.0", base))  # as PX4 binds its links
        assert not _ports_free(base, 1)
    finally:
        s.close()
    assert _ports_free(base, 1)
