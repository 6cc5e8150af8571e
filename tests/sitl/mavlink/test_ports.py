"""Ports for arducopter instances survnet starts: outside the kernel's ephemeral range, no overlap.

arducopter binds SERIAL1/2 (base+2, base+3) only after its first client connects; a port of the
ephemeral range can be taken meanwhile by any outgoing connection, and the instance then exits
with "bind failed". These tests need no arducopter binary.
"""

import socket

from bridge.sitl import ardupilot
from bridge.sitl.ardupilot import _ephemeral_range, _free_block, _free_udp_port


def test_blocks_are_outside_the_ephemeral_range_and_never_overlap():
    lo, hi = _ephemeral_range()
    taken: set[int] = set()
    blocks = [_free_block(taken) for _ in range(16)]
    ports = [b + o for b in blocks for o in (0, 2, 3)]
    assert len(set(ports)) == len(ports)
    assert all(not lo <= p <= hi and 1024 < p <= 65535 for p in ports)
    assert set(ports) <= taken
    for p in ports:  # each one free: an instance can bind it
        with socket.socket() as s:
            s.bind(("127.0.0.1", p))


def test_a_narrow_free_range_is_respected(monkeypatch):
    monkeypatch.setattr(ardupilot, "_ephemeral_range", lambda: (10000, 65000))
    taken: set[int] = set()
    for _ in range(8):
        base = _free_block(taken)
        assert 65000 < base and base + 3 <= 65535
    udp = _free_udp_port(set())
    assert 65000 < udp <= 65535


def test_a_port_in_use_is_never_chosen(monkeypatch):
    monkeypatch.setattr(ardupilot, "_ephemeral_range", lambda: (10000, 65520))  # candidates 65521-65532
    held = []
    try:
        for p in range(65521, 65533):  # every port held but one block's: 65527, 65529, 65530
            if p not in (65527, 65529, 65530):
                s = socket.socket()
                s.bind(("127.0.0.1", p))
                held.append(s)
        assert _free_block() == 65527
    finally:
        for s in held:
            s.close()
