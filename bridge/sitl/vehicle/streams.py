"""Streams: which messages the autopilot sends and how often (SET_MESSAGE_INTERVAL, each ACKed)."""

from __future__ import annotations

from typing import Iterator

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.sitl.vehicle.errors import CommandRejected


class Streams:
    """The streams part of :class:`~bridge.sitl.vehicle.client.VehicleClient`."""

    def set_interval(self, msg_id: int, rate_hz: float) -> Iterator[None]:
        """SET_MESSAGE_INTERVAL ``msg_id`` at ``rate_hz`` (<= 0: stop it), awaited."""
        interval_us = int(round(1e6 / rate_hz)) if rate_hz > 0 else -1
        yield from self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)

    def request_streams(self) -> Iterator[None]:
        """Own state at ``telemetry_rate_hz``, the autopilot's clock (SYSTEM_TIME) at ``clock_rate_hz``
        and its pre-arm health (SYS_STATUS) at 1 Hz (in an operation its battery, BATTERY_STATUS, at
        ``battery_rate_hz``); then the profile's unread streams stopped.

        PX4 streams ~430 messages a second unasked (ATTITUDE at 100 Hz, HIGHRES_IMU at 50 Hz, ...);
        none of them is read here, so they are stopped (a refusal is no failure: that stream stays).
        """
        if self.profile.speedup_param:  # not awaited: the clock-rate judgement uses it if it came
            self.link.send(mavlink.MAVLink_param_request_read_message(
                self.target_system, 1, self.profile.speedup_param.encode(), -1))
        local = self.cfg.position_source == "local"
        msg_id = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED if local else mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
        battery = ((mavlink.MAVLINK_MSG_ID_BATTERY_STATUS, self.cfg.battery_rate_hz),) if self.cfg.battery_rate_hz > 0 else ()
        for mid, rate_hz in ((msg_id, self.cfg.telemetry_rate_hz),
                             (mavlink.MAVLINK_MSG_ID_SYSTEM_TIME, self.cfg.clock_rate_hz),
                             (mavlink.MAVLINK_MSG_ID_SYS_STATUS, 1.0)) + battery:
            yield from self.set_interval(mid, rate_hz)
        off = [mid for mid in self.profile.streams_off if not (battery and mid == battery[0][0])]
        if off:  # the position message not read is streamed unasked too
            off.append(mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT if local else mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
        for mid in off:
            try:
                yield from self.set_interval(mid, 0.0)
            except CommandRejected:
                pass
