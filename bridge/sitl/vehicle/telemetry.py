"""Telemetry: what the autopilot reported, folded into the client's state.

Positions are field-origin NED (x north, y east from the field's south-west corner). ArduPilot's
bundled mocks share the field's origin as their EKF origin; PX4's local frame starts where each
vehicle booted (its GPS_GLOBAL_ORIGIN), so its LOCAL_POSITION_NED is shifted by that origin. A
vehicle whose home is far from its UAV's start corner (PX4's home is SIH's built-in one unless set,
about 9,000 km from a field near Canberra) is flown relative to its home: its home is taken as the
start corner, so the swarm flies the scenario's layout whatever the homes (a note says so).
"""

from __future__ import annotations

from collections import deque

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from bridge.models import wire
from bridge.sitl.vehicle.profiles import profile_for

#: A home farther than this from its UAV's start corner (m) is taken as the start corner.
REBASE_HORIZONTAL_M = 100.0
#: A home altitude farther than this from the field's (m) becomes the altitude reference.
REBASE_VERTICAL_M = 5.0


class Telemetry:
    """The autopilot's reported state (a part of :class:`~bridge.sitl.vehicle.client.VehicleClient`)."""

    def _init_telemetry(self, start_xy_m) -> None:
        self.profile = profile_for(mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)  # until the HEARTBEAT says
        self.heartbeat = None
        self.armed = False
        self.mode: int | None = None
        self.position_ned_m = np.full(3, np.nan)  # float32-valued, field-origin NED
        self.velocity_ned_m_s = np.full(3, np.nan)
        self.position_time_ms = -1
        self.statustext: deque[str] = deque(maxlen=20)
        self.n_heartbeats = 0
        self.home_known = False  # HOME_POSITION or GPS_GLOBAL_ORIGIN seen (EKF has an origin)
        self.home_amsl_m: float | None = None  # HOME_POSITION altitude (m AMSL)
        self.prearm_ok: bool | None = None  # SYS_STATUS pre-arm bit; None = not reported
        self._n_text = 0  # STATUSTEXTs received so far (to pick those that came with an ACK)
        self.start_xy_m = None if start_xy_m is None else np.asarray(start_xy_m, dtype=np.float64)
        self._local_offset_m: np.ndarray | None = None  # PX4: its EKF origin in field NED
        self._global_offset_m: np.ndarray | None = None  # a far home: (dx, dy) added, altitude reference
        self._alt_ref_m = self.cfg.origin.alt_m
        self.notes: list[str] = []  # things the engine reports as events (a rebased home)
        self.declared_speedup: float | None = None  # the profile's speedup_param, as the SITL answered
        # BATTERY_STATUS (requested in an operation, :mod:`.mission`): what the autopilot's battery
        # monitor says it used since boot or its last reset (mAh; energy in Wh); None: not heard yet
        self.battery_consumed_mah: float | None = None
        self.battery_consumed_wh: float | None = None
        #: its state of charge (%, BATTERY_STATUS battery_remaining); None: not heard or unknown (-1).
        #: PX4 SITL's simulated pack has no current sensor: this is all it says of the pack
        self.battery_remaining_pct: float | None = None
        self.param_values: dict[str, float] = {}  # PARAM_VALUEs heard, by name (a PARAM_SET's echo)

    def handle(self, msgs: list) -> None:
        """Fold messages from the autopilot into the client's state."""
        for m in msgs:
            t = m.get_type()
            if m.get_srcSystem() != self.target_system and self.heartbeat is not None:
                continue
            boot_ms = getattr(m, "time_boot_ms", None)
            if boot_ms is not None and t != "SET_POSITION_TARGET_LOCAL_NED":
                self._see_clock(boot_ms)
            if t == "HEARTBEAT":
                if m.type in (mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER) \
                        or m.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
                    continue
                if self.heartbeat is None or m.autopilot != self.heartbeat.autopilot:
                    self.profile = profile_for(m.autopilot)
                self.heartbeat = m
                self.n_heartbeats += 1
                self.target_system = m.get_srcSystem()
                self.armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                self.mode = int(m.custom_mode)
            elif t == "LOCAL_POSITION_NED" and self.cfg.position_source == "local":
                if self.profile.local_frame_own_origin:
                    if self._local_offset_m is None:
                        continue  # PX4: where its frame starts comes with GPS_GLOBAL_ORIGIN
                    self.position_ned_m = np.array([m.x, m.y, m.z], dtype=np.float64) + self._local_offset_m
                else:
                    self.position_ned_m = np.array([m.x, m.y, m.z], dtype=np.float64)
                self.velocity_ned_m_s = np.array([m.vx, m.vy, m.vz], dtype=np.float64)
                self.position_time_ms = int(m.time_boot_ms)
            elif t == "GLOBAL_POSITION_INT" and self.cfg.position_source == "global":
                if m.lat == 0 and m.lon == 0:
                    continue  # ArduPilot streams zeros until its EKF has an origin: not a position
                xy = wire.global_to_field_xy(m.lat, m.lon, self.cfg.origin)
                if self._global_offset_m is not None:
                    xy = xy + self._global_offset_m
                z = -(m.alt / 1000.0 - self._alt_ref_m)
                self.position_ned_m = np.array([xy[0], xy[1], z])
                self.velocity_ned_m_s = np.array([m.vx, m.vy, m.vz], dtype=np.float64) / 100.0
                self.position_time_ms = int(m.time_boot_ms)
            elif t == "HOME_POSITION":
                self.home_known = True
                self._see_home(m.latitude, m.longitude, m.altitude)
            elif t == "GPS_GLOBAL_ORIGIN":
                self.home_known = True
                if self._local_offset_m is None:  # used where the profile's local frame is its own
                    xy = wire.global_to_field_xy(m.latitude, m.longitude, self.cfg.origin)
                    self._local_offset_m = np.array([xy[0], xy[1], -(m.altitude / 1000.0 - self.cfg.origin.alt_m)])
            elif t == "SYS_STATUS":
                # ArduPilot marks the pre-arm bit present always, enabled only while some arming
                # check is on (ARMING_CHECK != 0), and healthy when armed or the checks pass
                # (GCS::update_sensor_status_flags): with the checks off it is never healthy, and
                # nothing is to be waited for. PX4 sets it healthy when the current mode can arm.
                bit = mavlink.MAV_SYS_STATUS_PREARM_CHECK
                enabled = m.onboard_control_sensors_present & m.onboard_control_sensors_enabled & bit
                self.prearm_ok = bool(m.onboard_control_sensors_health & bit) if enabled else None
            elif t == "BATTERY_STATUS" and m.id == 0:
                # current_consumed mAh and energy_consumed hJ, -1 when the monitor does not know
                self.battery_consumed_mah = float(m.current_consumed) if m.current_consumed >= 0 else None
                self.battery_consumed_wh = float(m.energy_consumed) / 36.0 if m.energy_consumed >= 0 else None
                self.battery_remaining_pct = float(m.battery_remaining) if m.battery_remaining >= 0 else None
            elif t == "COMMAND_ACK":
                self._acks.append(m)
            elif t == "PARAM_VALUE":
                self.param_values[str(m.param_id)] = float(m.param_value)
                if m.param_id == self.profile.speedup_param:
                    self.declared_speedup = float(m.param_value)
            elif t == "STATUSTEXT":
                self.statustext.append(str(m.text))
                self._n_text += 1

    def _see_home(self, lat_e7: int, lon_e7: int, alt_mm: int) -> None:
        """A home far from the UAV's start corner is taken as that corner (see the module doc)."""
        first = self.home_amsl_m is None
        self.home_amsl_m = alt_mm / 1000.0  # the takeoff's reference: PX4's EKF moves it by decimetres
        if not first or self.start_xy_m is None or self.cfg.position_source != "global":
            return  # the frame is chosen once, from the first HOME_POSITION
        home_xy = wire.global_to_field_xy(lat_e7, lon_e7, self.cfg.origin)
        far = float(np.hypot(*(home_xy - self.start_xy_m)))
        if far > REBASE_HORIZONTAL_M:
            self._global_offset_m = self.start_xy_m - home_xy
            self.notes.append(f"home at {lat_e7 / 1e7:.6f}, {lon_e7 / 1e7:.6f} is {far / 1000:.1f} km from its "
                              f"start corner: flown relative to its home, as if it were there")
        if abs(self.home_amsl_m - self.cfg.origin.alt_m) > REBASE_VERTICAL_M:
            self._alt_ref_m = self.home_amsl_m
            self.notes.append(f"home altitude {self.home_amsl_m:.1f} m AMSL, not the field's "
                              f"{self.cfg.origin.alt_m:g} m: altitudes are above its home")

    @property
    def altitude_reference_amsl_m(self) -> float:
        """The AMSL altitude (m) that :attr:`altitude_m` is measured from, fixed once chosen (PX4's
        later HOME_POSITIONs move its home by a metre or more while its EKF settles)."""
        return self._alt_ref_m

    @property
    def altitude_m(self) -> float:
        """Height above the origin (m, up), NaN before the first position."""
        return float(-self.position_ned_m[2])

    @property
    def has_position(self) -> bool:
        """A real position fix has arrived (never the zeros streamed before the EKF origin)."""
        return self.position_time_ms >= 0

    @property
    def in_mission_mode(self) -> bool:
        """The HEARTBEAT shows the firmware's mission mode (GUIDED on ArduPilot, OFFBOARD on PX4)."""
        return self.profile.is_mission_mode(self.mode)

    def state(self) -> str:
        """One line of what the client last saw (for error messages)."""
        mode = self.profile.mode_name(self.mode)
        pos = (f"position ({self.position_ned_m[0]:.1f}, {self.position_ned_m[1]:.1f}, {self.altitude_m:.1f} m up)"
               if self.has_position else "no position yet")
        texts = f", last text {self.statustext[-1]!r}" if self.statustext else ""
        return (f"mode {mode}, {'armed' if self.armed else 'disarmed'}, {pos}, "
                f"autopilot time {self.autopilot_now():.1f} s{texts}")
