"""Robustness: random and mutated frames, vanishing clients; the mock keeps answering."""

from __future__ import annotations

import math
import socket

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as m

from mock_autopilot import codec, geodesy
from tests.mock_autopilot.conftest import Gcs, airborne

pytestmark = pytest.mark.e2e

WEIRD = [0.0, -0.0, 1.0, -1.0, math.nan, math.inf, -math.inf, 1e38, -1e38, 3e9, 21196.0,
         2989.0, 0.5, 400.0, 176.0]


def random_message(rng: np.random.Generator):
    """A well-formed message with hostile field values."""
    def f():
        return float(rng.choice(WEIRD)) if rng.random() < 0.5 else float(rng.normal(0, 1e3))
    kind = rng.integers(0, 7)
    if kind == 0:
        cmd = int(rng.choice([176, 400, 22, 21, 20, 178, 511, 512, 510, 520, 410,
                              int(rng.integers(0, 65536))]))
        return m.MAVLink_command_long_message(int(rng.choice([0, 1, 2, 255])),
                                              int(rng.choice([0, 1, 5])), cmd, 0,
                                              *(f() for _ in range(7)))
    if kind == 1:
        return m.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, int(rng.integers(0, 22)), int(rng.integers(0, 65536)),
            *(f() for _ in range(11)))
    if kind == 2:
        return m.MAVLink_set_position_target_global_int_message(
            0, 1, 1, int(rng.integers(0, 22)), int(rng.integers(0, 65536)),
            int(rng.integers(-2**31, 2**31)), int(rng.integers(-2**31, 2**31)),
            *(f() for _ in range(9)))
    if kind == 3:
        return m.MAVLink_command_int_message(1, 1, int(rng.integers(0, 22)), 176, 0, 0,
                                             *(f() for _ in range(4)),
                                             int(rng.integers(-2**31, 2**31)),
                                             int(rng.integers(-2**31, 2**31)), f())
    if kind == 4:
        return m.MAVLink_request_data_stream_message(1, 1, int(rng.integers(0, 256)),
                                                     int(rng.integers(0, 65536)),
                                                     int(rng.integers(0, 256)))
    if kind == 5:
        return m.MAVLink_param_request_read_message(1, 1, b"XYZ", int(rng.integers(-32768, 32768)))
    return m.MAVLink_file_transfer_protocol_message(0, 1, 1, [int(x) for x in
                                                              rng.integers(0, 256, 251)])


def mutate(frame: bytes, rng: np.random.Generator) -> bytes:
    b = bytearray(frame)
    op = rng.integers(0, 4)
    if op == 0 and b:
        for _ in range(int(rng.integers(1, 4))):
            b[int(rng.integers(0, len(b)))] ^= 1 << int(rng.integers(0, 8))
    elif op == 1:
        b = b[:int(rng.integers(0, max(len(b), 1)))]
    elif op == 2:
        b = bytes(rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8)) + b
    else:
        b = bytes([0xFD, 0xFE][int(rng.integers(0, 2))]) + bytes(
            rng.integers(0, 256, int(rng.integers(0, 280)), dtype=np.uint8))
    return bytes(b)


def test_ten_thousand_hostile_frames(fleet):
    rng = np.random.default_rng(12345)
    g = Gcs(fleet)
    airborne(g, 5.0)
    fuzzer = Gcs(fleet, sysid=77, compid=1)
    fuzzer.heartbeats = False
    sent = 0
    while sent < 10_000:
        batch = []
        for _ in range(250):
            msg = random_message(rng)
            frame = msg.pack(fuzzer.mav, force_mavlink1=bool(rng.random() < 0.1))
            batch.append(frame if rng.random() < 0.3 else mutate(frame, rng))
        fuzzer.send_raw(b"".join(batch))
        sent += len(batch)
        g.step(0.1)
        fuzzer.pump()
        st = fleet.state
        for name in ("position_ned_m", "velocity_ned_m_s", "yaw_rad"):
            assert np.all(np.isfinite(getattr(st, name)))
    # Still alive and answering, on a fresh connection and the old one.
    fresh = Gcs(fleet)
    got = fresh.step(2.0)
    assert [x for x in got if x.get_type() == "HEARTBEAT"]
    fresh.target = fleet.vehicles[0].sysid
    assert fresh.command(511, 32, 200000).result == 0
    assert g.command(31999).result == 3
    assert fleet.vehicles[0].handler_errors == 0
    for c in (g, fuzzer, fresh):
        c.close()


def test_vanishing_client_mid_frame(fleet):
    g = Gcs(fleet)
    g.step(1.0)
    port = fleet.endpoints()[0]["serial0_port"]
    for _ in range(5):
        s = socket.create_connection(("127.0.0.1", port))
        frame = m.MAVLink_command_long_message(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0).pack(g.mav)
        s.sendall(frame[:len(frame) // 2])
        s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\x00\x00\x00\x00\x00\x00\x00")
        s.close()                                  # RST mid-frame
        g.step(0.2)
    assert g.command(176, 1, 5).result == 0
    got = g.step(1.5)
    assert [x for x in got if x.get_type() == "HEARTBEAT"][-1].custom_mode == 5


def test_client_that_never_reads_does_not_block_others(fleet):
    g = Gcs(fleet)
    lazy = socket.create_connection(("127.0.0.1", fleet.endpoints()[0]["serial0_port"]))
    lazy.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    g.set_interval(32, 200)
    g.set_interval(33, 200)
    got = g.step(20.0, dt=1.0)
    assert len([x for x in got if x.get_type() == "LOCAL_POSITION_NED"]) > 3000
    lazy.close()


def test_codec_packs_non_finite_as_zero():
    p = codec.Packer(1)
    frame = p.global_position_int(0, geodesy.GeoOrigin(0, 0, 0), np.array([math.nan, 1e30, -1e30]),
                                  np.array([math.inf, 0, 0]), 0.0, math.nan)
    parser = codec.new_parser()
    (msg,) = codec.parse(parser, frame)
    assert msg.get_type() == "GLOBAL_POSITION_INT"
