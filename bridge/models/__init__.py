"""Pure models of the bridge: numpy only, no pymavlink, no sockets.

``wire`` (units and rounding of MAVLink's wire types), ``telemetry`` (what each UAV hears of the
ground swarm) and ``radio`` (who hears a UAV's broadcast, when). Both engines use them; the config
imports their parameter classes; the sitl servers wrap them with sockets.
"""
