"""MAVLink plumbing of the sitl engine: codec and framing (the frames themselves are the mock's,
:mod:`mock_autopilot.codec`), links and their transports, servers, signing, tlogs. The link URL and
key-file forms they open are :mod:`bridge.forms`."""
