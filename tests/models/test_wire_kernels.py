"""The compiled hot paths of the wire rounding give numpy's numbers bit for bit.

mock_autopilot/geodesy.py and bridge/models/wire.py run 1-D batches through compiled loops that
repeat numpy's operations; the numpy versions stay as the fallback for other shapes and edge
cases, and are the reference here (the pinned runs depend on the bits).
"""

import numpy as np
import pytest

from bridge.models import wire
from mock_autopilot import geodesy
from mock_autopilot.geodesy import GeoOrigin

ORIGINS = [GeoOrigin(), GeoOrigin(48.0, 11.0, 500.0), GeoOrigin(10.0, 179.9999, 0.0), GeoOrigin(-89.99, -179.9, 0.0)]


@pytest.mark.parametrize("origin", ORIGINS)
def test_offset_and_distance_equal_numpy(origin):
    rng = np.random.default_rng(1)
    for scale in (1e-3, 1.0, 1e3, 1e6):
        n, e = rng.uniform(-2e4, 2e4, (2, 300)) * scale
        n[0], e[1], n[2] = np.nan, np.inf, -np.inf
        lat, lon = geodesy.offset_e7(origin, n, e)
        ref = geodesy._offset_numpy(origin, n, e)
        assert lat.tobytes() == ref[0].tobytes() and lon.tobytes() == ref[1].tobytes()
        north, east = geodesy.distance_ne_m(origin, lat, lon)
        ref = geodesy._distance_numpy(origin, lat, lon)
        assert north.tobytes() == ref[0].tobytes() and east.tobytes() == ref[1].tobytes()


def test_adsb_integers_equal_numpy():
    rng = np.random.default_rng(2)
    v = rng.normal(0, 3, (500, 2)) * rng.choice([0.001, 1, 100, 1e4], (500, 1))
    v[:5] = [[0.0, 0.0], [-0.0, 1e-300], [1.0, -1e-12], [-1.0, 0.0], [700.0, 0.0]]
    speed = np.hypot(v[:, 0], v[:, 1])
    heading = np.degrees(np.arctan2(v[:, 1], v[:, 0])) % 360.0
    ok, cdeg, cm_s = wire._adsb_integers(heading, speed)
    assert ok
    assert cdeg.tobytes() == (np.rint(heading * 100.0).astype(np.int64) % 36000).tobytes()
    assert cm_s.tobytes() == np.clip(np.rint(speed * 100.0), 0, 65535).astype(np.int64).tobytes()
    assert not wire._adsb_integers(np.array([np.nan]), np.array([1.0]))[0]


@pytest.mark.filterwarnings("ignore:invalid value encountered in cast:RuntimeWarning")
def test_a_garbled_velocity_still_encodes():
    f = wire.ground_to_adsb(np.array([1, 2]), np.zeros((2, 2)), np.array([[np.nan, 1.0], [1.0, 0.0]]), GeoOrigin())
    assert f.heading_cdeg[1] == 0 and f.hor_velocity_cm_s[1] == 100


def test_setpoints_round_through_float32_as_numpy():
    rng = np.random.default_rng(3)
    v = rng.normal(0, 3, (5000, 2)) * rng.choice([1e-40, 1e-3, 1.0, 1e3], (5000, 1))
    v[:3] = [[np.nan, np.inf], [-np.inf, -0.0], [1e-46, -1e-46]]
    ref = np.zeros((5000, 3))
    ref[:, :2] = np.where(np.isfinite(v), v, 0.0)
    assert wire.commands_wire(v).tobytes() == wire.f32(ref).tobytes()
    assert wire.command_wire(v[0]).tolist() == [0.0, 0.0, 0.0]
