"""MAVLink plumbing of the sitl engine: codec and framing, links and their transports, servers,
signing, tlogs, link URLs and key files."""
