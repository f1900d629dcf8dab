"""A mission's own ports: checked against real sockets, never shared."""

import socket

import pytest

from achord_sim import run_isolation
from achord_sim.deployment import HOST, Layout
from achord_sim.run_isolation import IsolationError

ROBOTS = ('spot1', 'spot2')


def _layout(base):
    return Layout('base', ROBOTS, base)


def _free_block():
    """Return a port base above the DDS ports of domains 0..100 whose whole layout is free now."""
    for base in range(40000, 60000, 1000):
        if all(run_isolation.port_free(p, port)
               for p, port in run_isolation.layout_ports(_layout(base))):
            return base
    pytest.skip('no free port block on this machine')


def test_a_taken_port_moves_the_default_base_up_and_stops_an_explicit_one():
    base = _free_block()
    layout = _layout(base)
    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind((HOST, layout.mesh_port('spot2')))
    try:
        moved = run_isolation.choose_port_base(_layout, base, explicit=False, domain_id=5)
        assert moved > base and (moved - base) % run_isolation.PORT_BASE_STEP == 0
        ports = [port for _, port in run_isolation.layout_ports(_layout(moved))]
        assert layout.mesh_port('spot2') not in ports
        with pytest.raises(IsolationError,
                           match=f'--port-base {base}: UDP port {base + 102} is in use'):
            run_isolation.choose_port_base(_layout, base, explicit=True, domain_id=5)
    finally:
        taken.close()
    assert run_isolation.choose_port_base(_layout, base, explicit=True, domain_id=5) == base


def test_the_radio_api_port_is_checked_as_tcp():
    base = _free_block()
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.bind((HOST, _layout(base).radio_api_port))
    server.listen()
    try:
        with pytest.raises(IsolationError, match=f'TCP port {base + 200} is in use'):
            run_isolation.choose_port_base(_layout, base, explicit=True, domain_id=5)
    finally:
        server.close()


def test_the_runs_own_dds_ports_are_skipped():
    # Domain 4's block starts at 7400 + 4 * 250 = 8400: its discovery and first participants'
    # ports would be bound by DDS after the check.
    assert 8400 in run_isolation.dds_ports(4) and 8460 not in run_isolation.dds_ports(4)
    every_port_free = (lambda protocol, port: True)
    assert run_isolation.choose_port_base(_layout, 8400, explicit=False, domain_id=4,
                                          is_free=every_port_free) == 9400
    with pytest.raises(IsolationError, match='UDP port 8400 is one DDS domain 4 opens'):
        run_isolation.choose_port_base(_layout, 8400, explicit=True, domain_id=4,
                                       is_free=every_port_free)
    assert run_isolation.choose_port_base(_layout, 8400, explicit=True, domain_id=5,
                                          is_free=every_port_free) == 8400


def test_every_base_taken_is_a_clear_error():
    with pytest.raises(IsolationError, match='no free port base among 7400..26400'):
        run_isolation.choose_port_base(_layout, 7400, explicit=False, domain_id=0,
                                       is_free=lambda protocol, port: False)
    with pytest.raises(IsolationError, match='out of range'):
        run_isolation.choose_port_base(_layout, 65500, explicit=True, domain_id=1)


def test_a_claimed_domain_starts_its_own_port_block():
    every_port_free = (lambda protocol, port: True)
    assert run_isolation.choose_port_base(_layout, 7400, explicit=False, domain_id=3, start=2,
                                          is_free=every_port_free) == 9400
    only_the_last = (lambda protocol, port: port >= 26400)
    assert run_isolation.choose_port_base(_layout, 7400, explicit=False, domain_id=19,
                                          start=18, is_free=only_the_last) == 26400
    # Round: the last block is followed by the first.
    none_above = (lambda protocol, port: port < 8400)
    assert run_isolation.choose_port_base(_layout, 7400, explicit=False, domain_id=20,
                                          start=19, is_free=none_above) == 7400
