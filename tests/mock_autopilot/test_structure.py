"""The mock's structure: one dispatch mechanism keyed by pymavlink names, small modules."""

from __future__ import annotations

import pathlib

import pytest
from pymavlink.dialects.v20 import ardupilotmega as m

from mock_autopilot.dispatch import COMMANDS, INCOMING, OUTGOING, Registry
from mock_autopilot.vehicle import STREAM_GROUPS, STREAMABLE

PKG = pathlib.Path(__file__).resolve().parents[2] / "mock_autopilot"


def test_no_module_over_600_lines():
    sizes = {p.name: len(p.read_text().splitlines()) for p in PKG.glob("*.py")}
    assert max(sizes.values()) <= 600, sizes


def test_every_registry_key_is_a_known_pymavlink_id():
    assert all(k in m.mavlink_map for k in INCOMING.keys() | OUTGOING.keys())
    cmds = set(m.enums["MAV_CMD"])
    assert COMMANDS.keys() <= cmds
    assert {m.MAVLINK_MSG_ID_MISSION_REQUEST, m.MAVLINK_MSG_ID_MISSION_REQUEST_INT} <= INCOMING.keys()


def test_stream_groups_only_name_produced_messages():
    assert STREAMABLE == OUTGOING.keys()
    for group, ids in STREAM_GROUPS.items():
        assert set(ids) <= STREAMABLE, group


def test_a_key_registered_twice_is_an_error():
    r = Registry("test")
    r(1)(lambda: None)
    with pytest.raises(ValueError):
        r(1)(lambda: None)
