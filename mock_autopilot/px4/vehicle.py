"""One simulated PX4 v1.15 multicopter (SIH quad) around one dynamics row: the PX4 profile.

:class:`Px4Vehicle` holds the state; its behaviour is split along PX4's modules, one mixin each:

* :mod:`mock_autopilot.px4.commander` (``Commander``): health, arming, intended mode, failsafes,
  land detector, auto-disarm;
* :mod:`mock_autopilot.px4.navigator` (``Navigator``): what each nav state flies;
* :mod:`mock_autopilot.px4.mavlink` (``Px4Mavlink``): received messages, streams, who hears what;
* :mod:`mock_autopilot.px4.commands` (``Px4Commands``): commands and their results;
* :mod:`mock_autopilot.px4.telemetry` (``Px4Telemetry``): message builders;
* :mod:`mock_autopilot.px4.battery` (``Px4Battery``): the pack, its estimate, the battery failsafe.

It shares with the ArduPilot profile the transport, the channels, the codec, the dispatch
mechanism (its own tables) and the dynamics core; the fleet drives it through the same calls
(``handle``, ``tick``, ``send_due_streams``, ``dyn_params``). All times are simulated µs.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from mock_autopilot import codec, geodesy
from mock_autopilot import dynamics as dyn
from mock_autopilot.channel import Channel
from mock_autopilot.params import ParamStore
from mock_autopilot.px4.battery import Px4Battery
from mock_autopilot.px4.boot import Px4BootProfile
from mock_autopilot.px4.commander import Commander, Px4Health
from mock_autopilot.px4.commands import Px4Commands
from mock_autopilot.px4.mavlink import Px4Mavlink
from mock_autopilot.px4.modes import NavState
from mock_autopilot.px4.navigator import Navigator, Offboard
from mock_autopilot.px4.telemetry import HeightWander, HorizontalWander, Px4Telemetry

M = mavlink2


class Px4Vehicle(Px4Mavlink, Px4Commands, Px4Telemetry, Commander, Navigator, Px4Battery):
    """The PX4 autopilot logic of instance ``index`` (dynamics row ``index`` of the fleet)."""

    firmware = "px4"

    def __init__(self, index: int, params: ParamStore, origin: geodesy.GeoOrigin,
                 channels: list[Channel], state_ref: Callable[[], dyn.DynamicsState],
                 target: dyn.Target, epoch_unix_us: int, boot: Px4BootProfile) -> None:
        self.index = index
        self.params = params
        self.origin = origin                  # the fleet's NED frame (the dynamics' coordinates)
        self.channels = channels
        self._state = state_ref
        self.target = target
        self.epoch_unix_us = epoch_unix_us
        self.boot = boot
        self.rng = np.random.default_rng(np.random.SeedSequence([int(params["SIM_SEED"]) & 0xFFFFFFFF, index]))
        self.now_us = 0
        self.boot_us = 0                       # PX4 SITL's clock runs from its start
        #: EKF2's local origin: where it booted (LOCAL_POSITION_NED, setpoints, GPS_GLOBAL_ORIGIN)
        self.ekf_origin_ned_m = state_ref().position_ned_m[index].copy()
        lat, lon = codec.ned_to_latlon_e7(origin, float(self.ekf_origin_ned_m[0]), float(self.ekf_origin_ned_m[1]))
        self.ekf_origin = geodesy.GeoOrigin(lat * 1e-7, lon * 1e-7, origin.alt_m - float(self.ekf_origin_ned_m[2]))
        self.origin_us = 0
        self.origin_sent: set = set()          # packers (links) GPS_GLOBAL_ORIGIN went out on
        self.health = Px4Health()
        self.armed = False
        self.armed_us: int | None = None
        self.taken_off = False                 # _have_taken_off_since_arming
        self.landed = True
        self.landed_us: int | None = None
        self.ground_since_us: int | None = None
        self.user_intended = NavState.AUTO_LOITER    # UserModeIntention's initial mode
        self.nav_after_disarm = NavState.AUTO_LOITER
        self.nav_state = NavState.AUTO_LOITER
        self.nav_state_us = 0
        self.status_changed_us = 0
        self.failsafe_action = "none"
        self.home_set = False
        self.home_ned_m = self.ekf_origin_ned_m.copy()
        self.height_wander = HeightWander(params["SIM_HGT_WANDER"], int(params["SIM_SEED"]), index)
        self.xy_wander = HorizontalWander(params["SIM_XY_WANDER"], int(params["SIM_SEED"]), index)
        #: the setpoint as PX4 holds it, on its estimate (POSITION_TARGET_LOCAL_NED; the dynamics
        #: target is the truth's: Navigator._fly_on_estimate)
        self.sp_pos_ned_m = np.full(3, np.nan)
        self.sp_vel_ned_m_s = np.zeros(3)
        self.home_err_m = 0.0                  # the height estimate's error when home was set
        self.home_yaw_rad = 0.0
        self.home_us = 0
        self.hold_ned_m = self.ekf_origin_ned_m.copy()
        self.braking = False
        self.approach = False                  # closing the last of a takeoff's climb in loiter
        self.climb = None
        self.takeoff_alt_amsl_m = float("nan")
        self.takeoff_latlon = None
        self.rtl_alt_m = 0.0
        self.rtl_phase = "climb"
        self.offboard = Offboard()
        self.handler_errors = 0
        self.seen: dict[str, set[tuple[int, int]]] = {ch.name: set() for ch in channels}
        self.gcs_heartbeat_us: dict[str, int] = {}
        self.text_ids: dict[str, int] = {}
        self._att_cache: tuple = (-1, (0.0, 0.0, 0.0))     # (now_us, attitude) for the streams
        self.reject_shown_us = -10**9              # last "Switching to ... not available"
        self.command_src: tuple[int, int] = (0, 0)  # the command being handled came from
        self.link_streams: dict[str, dict[int, float]] = {}
        self.dyn_params = dyn.DynamicsParams.from_px4(params.as_dict())
        self._bat_init()

    @property
    def sysid(self) -> int:
        return int(self.params["MAV_SYS_ID"]) & 0xFF

    @property
    def mode(self) -> NavState:
        """The nav state (what the HEARTBEAT shows)."""
        return self.nav_state

    @property
    def uptime_us(self) -> int:
        return self.now_us - self.boot_us

    @property
    def time_boot_ms(self) -> int:
        return self.uptime_us // 1000

    def mavlink_start_us(self) -> int:
        """Vehicle time at which the mavlink module starts (HEARTBEAT, replies)."""
        return int(round(self.boot_times().mavlink_s * 1e6))

    def _pos(self) -> np.ndarray:
        return self._state().position_ned_m[self.index]

    def _est_pos(self) -> np.ndarray:
        """Where PX4's navigator thinks it is: the truth with EKF2's height error (the frame its
        held heights are in; Navigator._fly_on_estimate flies the truth to them)."""
        p = self._pos().copy()
        p[2] += self.height_wander.at(self.now_us)[0]
        return p

    def _vel(self) -> np.ndarray:
        return self._state().velocity_ned_m_s[self.index]

    def latlon_to_ne(self, lat_e7: float, lon_e7: float) -> tuple[float, float]:
        """degE7 to the fleet frame's north/east (m)."""
        return codec.latlon_e7_to_ned(self.origin, lat_e7, lon_e7)

    def _set_home(self, ned_m: np.ndarray | None = None) -> None:
        """HomePosition::setHomePosition: here (on the ground) or the point given."""
        self.home_ned_m = (self._pos().copy() if ned_m is None else np.asarray(ned_m, dtype=float))
        self.home_yaw_rad = float(self._state().yaw_rad[self.index])
        self.home_err_m = self.height_wander.at(self.now_us)[0] if ned_m is None else 0.0
        self.home_set, self.home_us = True, self.uptime_us
        if not self.origin_us:
            self.origin_us = self.uptime_us
        for ch in self.channels:        # home_position updated: the stream sends it at once
            if M.MAVLINK_MSG_ID_HOME_POSITION in ch.next_due_us:
                ch.next_due_us[M.MAVLINK_MSG_ID_HOME_POSITION] = self.now_us

    def params_changed(self) -> None:
        """A PARAM_SET: the flight model follows its parameters."""
        self.dyn_params = dyn.DynamicsParams.from_px4(self.params.as_dict())
        for ch in self.channels:
            ch.packer.set_sysid(self.sysid)

    def tick(self, now_us: int, dt_us: int) -> None:
        """Commander and navigator at the fleet's logic rate (10 Hz, PX4's health-check rate)."""
        self.now_us = now_us
        self._bat_tick(dt_us)
        self._update_health()
        self._land_detector()
        if self.nav_state == NavState.AUTO_TAKEOFF and self.armed and self._takeoff_reached():
            self.change_mode(NavState.AUTO_LOITER)   # mission_result.finished: loiter
        self._resolve_nav_state()
        if self.armed:
            self._auto_disarm()
            if not self.armed:
                # Commander updates the nav state in the same cycle as the disarm: the next
                # HEARTBEAT shows the mode after it (AUTO.LOITER, STANDBY), never AUTO.LAND disarmed
                self._resolve_nav_state()
        self._write_target()
