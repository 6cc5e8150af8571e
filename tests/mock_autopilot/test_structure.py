"""The mock's structure: one dispatch mechanism keyed by pymavlink names, small modules."""

from __future__ import annotations

import pathlib

import pytest
from pymavlink.dialects.v20 import ardupilotmega as m

from mock_autopilot.dispatch import COMMANDS, INCOMING, OUTGOING, Registry
from mock_autopilot.telemetry import STREAM_GROUPS, STREAMABLE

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


def test_the_px4_profile_lives_in_its_own_package_with_its_own_tables():
    """Each firmware's differences in one profile: the ArduPilot vehicle's modules never mention
    PX4; the PX4 profile's modules are small; its tables hold known pymavlink ids only."""
    from mock_autopilot.px4 import mavlink as px4_mavlink
    from mock_autopilot.px4.vehicle import Px4Vehicle  # noqa: F401 - registers the handlers
    ardupilot = ("vehicle", "gcs", "telemetry", "flightmodes", "arming", "boot", "failsafe", "mission",
                 "auto", "service", "rc", "modes", "signing", "channel", "transport", "dispatch")
    for name in ardupilot:
        assert "px4" not in (PKG / f"{name}.py").read_text().lower(), name
    sizes = {p.name: len(p.read_text().splitlines()) for p in (PKG / "px4").glob("*.py")}
    sizes["firmware.py"] = len((PKG / "firmware.py").read_text().splitlines())
    assert max(sizes.values()) <= 400, sizes
    assert all(k in m.mavlink_map for k in px4_mavlink.INCOMING.keys() | px4_mavlink.OUTGOING.keys())
    assert px4_mavlink.COMMANDS.keys() <= set(m.enums["MAV_CMD"])
    assert not px4_mavlink.KNOWN_SILENT & px4_mavlink.OUTGOING.keys()
    assert set(px4_mavlink.ONBOARD_STREAMS) <= px4_mavlink.OUTGOING.keys()
