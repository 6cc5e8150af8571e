"""COMMAND_LONG over UDP is sent again when its ACK does not come (MAVLink's command protocol):
a datagram lost on a loaded machine failed a PX4 start-up at SET_MESSAGE_INTERVAL."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.sitl.mavlink.link import connect
from bridge.sitl.vehicle.client import VehicleClient, drive
from bridge.sitl.vehicle.connection import ClientConfig
from bridge.sitl.vehicle.errors import LinkTimeout
from mock_autopilot import MockFleet
from mock_autopilot.px4.link import Px4Ports


@pytest.fixture
def px4_client():
    fleet = MockFleet(1, base_port=0, lockstep=True, boot="fast", firmware="px4", px4_ports=Px4Ports.free())
    fleet.start()
    link = connect(fleet.endpoints()[0]["url"], 255, 190, lambda: fleet.sim_time_s)
    client = VehicleClient(link, lambda: fleet.sim_time_s, ClientConfig())
    tick = lambda: fleet.advance(0.1)  # noqa: E731
    client.send_heartbeat()
    drive([client.wait_heartbeat()], tick)
    yield client, link, tick
    link.close()
    fleet.close()


def _drop_commands(link, n: int) -> list:
    """The next ``n`` COMMAND_LONGs sent on ``link`` are lost; returns the confirmations sent."""
    send, sent = link.send, []

    def lossy(msg):
        if msg.get_type() == "COMMAND_LONG":
            sent.append(msg.confirmation)
            if len(sent) <= n:
                return b""
        return send(msg)
    link.send = lossy
    return sent


def test_a_lost_command_is_sent_again_with_its_confirmation_counted(px4_client):
    client, link, tick = px4_client
    sent = _drop_commands(link, 1)
    drive([client.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_SYSTEM_TIME, 1e6)], tick)
    assert sent == [0, 1]


def test_a_command_lost_every_time_fails_saying_how_often_it_went(px4_client):
    client, link, tick = px4_client
    sent = _drop_commands(link, 99)
    with pytest.raises(LinkTimeout, match=r"COMMAND_ACK of MAV_CMD_SET_MESSAGE_INTERVAL \(3 sends\)"):
        drive([client.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_SYSTEM_TIME, 1e6)], tick)
    assert sent == [0, 1, 2]
