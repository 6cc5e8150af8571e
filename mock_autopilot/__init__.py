"""mock_autopilot: a MAVLink multicopter that flies like ArduCopter 4.7 in GUIDED.

A black box for the bridge and for ground stations: it imports none of survnet's other
packages. ``MockFleet`` runs N vehicles on TCP ports laid out as ArduPilot SITL's serial
ports, in real time (scaled) or in lockstep; ``mock_autopilot.dynamics`` is the pure,
vectorised flight model that the in-process engine calls directly.
"""

from mock_autopilot.modes import CopterMode

__all__ = ["MockFleet", "FleetError", "CopterMode", "DEFAULT_HOME"]

_FLEET_NAMES = ("MockFleet", "FleetError", "DEFAULT_HOME")


def __getattr__(name: str):
    # The fleet (pymavlink, sockets, every vehicle module: about 95 ms) is imported on first use,
    # so a user of the pure parts (mock_autopilot.geodesy, .dynamics) does not pay for it.
    if name in _FLEET_NAMES:
        from mock_autopilot import fleet  # noqa: PLC0415 - see above

        return getattr(fleet, name)
    raise AttributeError(f"module 'mock_autopilot' has no attribute {name!r}")
