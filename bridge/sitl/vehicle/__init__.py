"""One autopilot as a careful ground-control script sees it, split by what each part does.

As MAVSDK splits its ``System`` into plugins, the vehicle client is one object made of parts, each
in its own module:

- :mod:`.connection`: the link and the autopilot's clock, pumping, waits on that clock, commands;
- :mod:`.telemetry`: what the autopilot reported (HEARTBEAT, position, home, health, texts);
- :mod:`.streams`: which messages the autopilot sends, and how often (SET_MESSAGE_INTERVAL);
- :mod:`.action`: modes, arming, landing;
- :mod:`.offboard`: velocity setpoints (SET_POSITION_TARGET_LOCAL_NED) and their stream;
- :mod:`.mission`: an operation's steps (a spare waiting on the ground, the battery swap, flying out again);
- :mod:`.client`: :class:`~.client.VehicleClient`, the parts together, and the start-up sequence.

What differs between firmwares lives in one profile per firmware (:mod:`.profiles`,
:mod:`.profile_ardupilot`, :mod:`.profile_px4`), picked from the autopilot's HEARTBEAT: mode
numbers, the mission mode (GUIDED or OFFBOARD), how the vehicle gets from the ground into it, the
streams to silence and the setpoint rate the firmware needs. No other module asks which firmware
it talks to.
"""
