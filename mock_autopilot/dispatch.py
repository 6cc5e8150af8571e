"""The vehicle's one dispatch mechanism: tables keyed by pymavlink's named ids.

* ``INCOMING[MAVLINK_MSG_ID_*]``: ``handler(vehicle, msg, channel)`` for a received message;
* ``COMMANDS[MAV_CMD_*]``: ``handler(vehicle, params7, channel, post) -> MavResult`` for
  COMMAND_LONG / COMMAND_INT (``post``: callables run after the COMMAND_ACK is queued);
* ``OUTGOING[MAVLINK_MSG_ID_*]``: ``builder(vehicle, packer) -> bytes | None`` for a message
  the vehicle can send (streams, REQUEST_MESSAGE); None = not available now.

The tables are filled by decorators where the functions are defined (``gcs.py``,
``telemetry.py``), so a message's handling and its registration sit together; registering a
key twice is an error at import time.
"""

from __future__ import annotations

from typing import Callable


class Registry:
    """Functions by key (a pymavlink MAVLINK_MSG_ID_* or MAV_CMD_* constant)."""

    def __init__(self, what: str) -> None:
        self.what = what
        self._fns: dict[int, Callable] = {}

    def __call__(self, *keys: int) -> Callable[[Callable], Callable]:
        """Decorator: register the function under every key."""
        def register(fn: Callable) -> Callable:
            for key in keys:
                if key in self._fns:
                    raise ValueError(f"{self.what} {key} registered twice")
                self._fns[int(key)] = fn
            return fn
        return register

    def get(self, key: int) -> Callable | None:
        return self._fns.get(key)

    def __contains__(self, key: object) -> bool:
        return key in self._fns

    def keys(self) -> frozenset[int]:
        return frozenset(self._fns)


INCOMING = Registry("message handler")
COMMANDS = Registry("command handler")
OUTGOING = Registry("message builder")
