"""sitl.gcs_out: a ground station on UDP sees the vehicles' HEARTBEATs and the ground team as ADSB_VEHICLE."""

import socket
import threading
import time

import numpy as np
import pytest
from pymavlink import mavutil

from bridge.cli import main
from bridge.config import ConfigError, scenario_from_dict
from bridge.forms.urls import gcs_url_problem
from bridge.models import wire
from bridge.sitl.engine import run_sitl
from bridge.sitl.gcs_out import GcsForwarder
from bridge.sitl.mavlink import codec, framing
from mock_autopilot.geodesy import GeoOrigin

ORIGIN = GeoOrigin(-35.363261, 149.165230, 584.0)


def _free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Gcs:
    """A pymavlink ground station listening on udpin, collecting messages in a thread."""

    def __init__(self):
        self.port = _free_udp_port()
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.port}", source_system=240)
        self.msgs = []
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._run, daemon=True)
        self._th.start()

    def _run(self):
        while not self._stop.is_set():
            m = self.conn.recv_match(blocking=True, timeout=0.1)
            if m is not None and m.get_type() != "BAD_DATA":
                self.msgs.append(m)

    def close(self):
        time.sleep(0.3)  # let the last datagrams in
        self._stop.set()
        self._th.join(2)
        self.conn.close()


@pytest.mark.parametrize("url", ["tcp:127.0.0.1:14550", "udp:127.0.0.1", "udp:127.0.0.1:0", "udp:example.org:14550",
                                 "udp:127.0.0.1:99999"])
def test_bad_url_is_refused_by_config(url):
    assert gcs_url_problem(url)
    with pytest.raises(ConfigError, match="sitl.gcs_out"):
        scenario_from_dict({"engine": "sitl", "sitl": {"gcs_out": url}})


def test_bad_url_on_the_command_line_is_exit_2(capsys):
    assert main(["run", "scenarios/paper_boids.yaml", "--engine", "sitl", "--set", "sitl.gcs_out=udp:nowhere"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("survnet: error: ") and "sitl.gcs_out" in err and "Traceback" not in err


def test_forwarder_sends_vehicle_frames_not_planner_frames_and_adsb():
    gcs = _Gcs()
    fwd = GcsForwarder(f"udp:127.0.0.1:{gcs.port}", ORIGIN, ground_rate_hz=1000.0)
    try:
        vehicle = framing.new_encoder(3, 1)
        planner = framing.new_encoder(codec.PLANNER_SYSID, codec.PLANNER_COMPID)
        from pymavlink.dialects.v20 import ardupilotmega as mavlink

        hb = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0, 3)
        tap = fwd.tap(None)
        tap.write(framing.pack(vehicle, hb), 0.0)
        tap.write(framing.pack(planner, hb), 0.0)
        xy = np.column_stack([np.linspace(0, 900, 120), np.linspace(50, 950, 120)])
        assert fwd.ground(xy, np.zeros_like(xy))
    finally:
        gcs.close()
        fwd.close()
    hbs = [m for m in gcs.msgs if m.get_type() == "HEARTBEAT"]
    assert [m.get_srcSystem() for m in hbs] == [3]
    adsb = [m for m in gcs.msgs if m.get_type() == "ADSB_VEHICLE"]
    assert sorted(m.ICAO_address for m in adsb) == list(range(120))  # 120 x 50 B in several datagrams
    assert {m.get_srcSystem() for m in adsb} == {3}  # as the vehicle's ADS-B receiver
    got = wire.degE7_to_field(np.array([m.lat for m in adsb]), np.array([m.lon for m in adsb]), ORIGIN)
    np.testing.assert_allclose(got, xy[[m.ICAO_address for m in adsb]], atol=0.05)
    assert adsb[0].callsign.startswith("G")


def test_forwarder_rate_limits_ground_and_never_raises_without_listener():
    t = [0.0]
    fwd = GcsForwarder(f"udp:127.0.0.1:{_free_udp_port()}", ORIGIN, ground_rate_hz=2.0, clock=lambda: t[0])
    xy = np.zeros((5, 2))
    assert fwd.ground(xy, xy)
    t[0] = 0.3
    assert not fwd.ground(xy, xy)
    t[0] = 0.6
    assert fwd.ground(xy, xy)  # nobody listens: sent into the void, no error
    fwd.close()


@pytest.mark.e2e
def test_sitl_run_feeds_a_ground_station():
    gcs = _Gcs()
    sc = scenario_from_dict({"seed": 3, "steps": 30, "ground": {"n_agents": 40}, "uav": {"mobility": "multicopter"},
                             "engine": "sitl", "output": {"plots": False},
                             "sitl": {"mock_base_port": 0, "gcs_out": f"udp:127.0.0.1:{gcs.port}",
                                      "gcs_ground_rate_hz": 50.0}})
    try:
        r = run_sitl(sc)
    finally:
        gcs.close()
    assert r.steps_done == 30
    hb_sysids = {m.get_srcSystem() for m in gcs.msgs if m.get_type() == "HEARTBEAT"}
    assert hb_sysids == {1, 2, 3, 4}  # every vehicle, and no planner (255)
    assert any(m.get_type() in ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT") for m in gcs.msgs)
    adsb = [m for m in gcs.msgs if m.get_type() == "ADSB_VEHICLE"]
    assert {m.ICAO_address for m in adsb} == set(range(40))
    last = {m.ICAO_address: m for m in adsb}
    got = wire.degE7_to_field(np.array([last[i].lat for i in range(40)]), np.array([last[i].lon for i in range(40)]),
                              GeoOrigin(sc.sitl.origin_lat_deg, sc.sitl.origin_lon_deg, sc.sitl.origin_alt_m))
    # the last update was at most a few steps before the end (ground speed <= ~2 m/s per step)
    final = r.ground_xy[-1]
    assert np.max(np.hypot(*(got - final).T)) < 30.0
    assert r.extra["gcs_out"]["frames_sent"] > len(adsb)
