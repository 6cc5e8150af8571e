"""The SITL engine: every command and every telemetry message crosses a real MAVLink link.

Modules, one job each:

- :mod:`bridge.sitl.codec`: all unit conversion (degE7, mm, cm/s, float32, NED <-> field x/y) and
  the transport-free MAVLink 2 encoder/decoder (``pymavlink.dialects.v20.ardupilotmega``);
- :mod:`bridge.sitl.tlog`: the MAVProxy ``.tlog`` writer (8-byte big-endian microseconds + frame);
- :mod:`bridge.sitl.link`: the only module that owns sockets (TCP client/server links);
- :mod:`bridge.sitl.vehicle_client`: the careful ground-control-script sequence, typed errors;
- :mod:`bridge.sitl.ground_telemetry`: the world-side ground-telemetry model (range, rate, noise,
  latency, loss) and its MAVLink server (ADSB_VEHICLE);
- :mod:`bridge.sitl.radio`: the UAV-to-UAV radio model (range, latency, loss) and its hub;
- :mod:`bridge.sitl.node`: one planner as a MAVLink client (three links, nothing else);
- :mod:`bridge.sitl.engine`: orchestration (lockstep against the bundled mocks, or real time).
"""
