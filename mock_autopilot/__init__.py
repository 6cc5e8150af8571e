"""mock_autopilot: a MAVLink multicopter that flies like ArduCopter 4.7 in GUIDED.

A black box for the bridge and for ground stations: it imports none of survnet's other
packages. ``MockFleet`` runs N vehicles on TCP ports laid out as ArduPilot SITL's serial
ports, in real time (scaled) or in lockstep; ``mock_autopilot.dynamics`` is the pure,
vectorised flight model that the in-process engine calls directly.
"""

from mock_autopilot.fleet import DEFAULT_HOME, FleetError, MockFleet
from mock_autopilot.modes import CopterMode

__all__ = ["MockFleet", "FleetError", "CopterMode", "DEFAULT_HOME"]
