"""The SITL engine: every command and every telemetry message crosses a real MAVLink link.

Modules, one job each (the units and link models they build on are pure, in :mod:`bridge.models`;
the URL and key-file forms in :mod:`bridge.forms`; the step loop is :mod:`bridge.run.loop`):

- :mod:`bridge.sitl.mavlink.codec`: the transport-free MAVLink 2 encoder/decoder
  (``pymavlink.dialects.v20.ardupilotmega``; layouts from pymavlink's own metadata);
  its framing half (frames without pymavlink's per-frame objects) is :mod:`bridge.sitl.mavlink.framing`,
  and ADSB_VEHICLE frames are built and cut in compiled loops (:mod:`bridge.sitl.mavlink._adsb_kernel`);
- :mod:`bridge.sitl.mavlink.tlog`: the MAVProxy ``.tlog`` writer (8-byte big-endian microseconds + frame);
- :mod:`bridge.sitl.mavlink.link`: one link over TCP, UDP or a serial port (the bridge's sockets; the
  transports under it are :mod:`bridge.sitl.mavlink.ports`);
- :mod:`bridge.sitl.mavlink.servers`: the world side's TCP and UDP servers;
- :mod:`bridge.sitl.vehicle`: one autopilot as a careful ground-control script sees it, in parts (link
  and clock, telemetry, streams, action, offboard) with one profile per firmware (ArduPilot, PX4);
- :mod:`bridge.sitl.ground_station`: the ground-telemetry server (ADSB_VEHICLE);
- :mod:`bridge.sitl.radio_hub`: the UAV-to-UAV radio hub;
- :mod:`bridge.sitl.node`: one planner as a MAVLink client (three links, nothing else);
- :mod:`bridge.sitl.external`: planners running elsewhere (``survnet plan``) and the world's sync;
- :mod:`bridge.sitl.autopilots`: where the autopilots come from (bundled mocks, URLs, launched SITLs);
- :mod:`bridge.sitl.ardupilot`, :mod:`bridge.sitl.px4`: starting, watching and stopping ArduCopter
  SITL (``--ardupilot``) and PX4 SITL (``--px4``);
- :mod:`bridge.sitl.gcs_out`: the UDP feed for a ground station (``sitl.gcs_out``);
- :mod:`bridge.sitl.engine`: orchestration (lockstep against the bundled mocks, or real time).
"""
