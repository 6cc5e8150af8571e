"""The vehicle client's typed failures (MAVSDK-Python raises ``OffboardError(result, ...)``)."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink


class VehicleError(RuntimeError):
    """Base of the client's typed failures."""


class LinkTimeout(VehicleError):
    """Something awaited from the autopilot did not come within the timeout.

    Attributes:
        what: what was awaited; timeout_s: how long (clock seconds); last: last relevant message or None.
    """

    def __init__(self, what: str, timeout_s: float, last=None) -> None:
        self.what, self.timeout_s, self.last = what, timeout_s, last
        super().__init__(f"timed out after {timeout_s:g} s waiting for {what}" + (f" (last: {last})" if last else ""))


class CommandRejected(VehicleError):
    """The autopilot answered a command with a non-zero MAV_RESULT.

    Attributes:
        command: MAV_CMD id; ack: the COMMAND_ACK message; result: its MAV_RESULT;
        statustext: the autopilot's STATUSTEXTs received around it (e.g. "Arm: Need Position Estimate").
    """

    def __init__(self, command: int, ack, statustext: list[str]) -> None:
        self.command, self.ack, self.statustext = command, ack, statustext
        self.result = int(ack.result)
        name = mavlink.enums["MAV_CMD"].get(command)
        res = mavlink.enums["MAV_RESULT"].get(self.result)
        super().__init__(f"{name.name if name else command} rejected: "
                         f"{res.name if res else self.result}" + (f" {statustext}" if statustext else ""))
