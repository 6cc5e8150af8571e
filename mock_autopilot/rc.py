"""SITL's simulated RC receiver and ArduCopter's flight-mode switch.

What a MAVLink client can see of it: RC_CHANNELS carries these values, and the flight-mode
channel (FLTMODE_CH, default 5) picks FLTMODE1..6 through ArduPilot's 6-position switch
(``RC_Channel::read_6pos_switch``) with its 200 ms debounce (``debounce_completed``). The
switch sets the mode only when its position *changes* (``read_mode_switch`` at 100 Hz), so
after the first reading at boot a GCS mode change holds until someone moves the switch.

Inputs, as in ArduPilot SITL:
* the receiver's own values: SITL's UDP RC defaults (``AP_RCProtocol_UDP::
  set_default_pwm_input_values``: 1500 1500 1000 1500 1800 1000 1000 1800), which the mock
  exposes as its parameters SIM_RCIN1..SIM_RCIN8 (PWM, us) so a user can "move a switch";
* RC_CHANNELS_OVERRIDE from the GCS whose sysid is SYSID_MYGCS (``handle_rc_channels_override``),
  each channel valid for RC_OVERRIDE_TIME seconds after it was sent (0 disables overrides,
  negative never times out).
"""

from __future__ import annotations

from dataclasses import dataclass, field

#: AP_RCProtocol_UDP::set_default_pwm_input_values (ArduCopter), channels 1..8, PWM us.
SITL_RC_DEFAULTS = (1500, 1500, 1000, 1500, 1800, 1000, 1000, 1800)
#: RC_Channel::RC_MIN_LIMIT_PWM / RC_MAX_LIMIT_PWM: a mode-switch pulse outside is an error.
RC_MIN_LIMIT_PWM = 800
RC_MAX_LIMIT_PWM = 2200
#: SWITCH_DEBOUNCE_TIME_MS in RC_Channel.cpp.
SWITCH_DEBOUNCE_US = 200_000
#: Upper bounds (PWM, exclusive) of switch positions 0..4 (read_6pos_switch); above is 5.
_SIX_POS_EDGES = (1231, 1361, 1491, 1621, 1750)
UINT16_MAX = 0xFFFF
#: SIM_RCIN<n> parameter names by channel number (index 0 unused).
_RCIN_NAMES = tuple(f"SIM_RCIN{c}" for c in range(len(SITL_RC_DEFAULTS) + 1))


def six_pos_position(pwm: int) -> int | None:
    """Switch position 0..5 of a pulse width (us), or None when it is out of limits."""
    if pwm <= RC_MIN_LIMIT_PWM or pwm >= RC_MAX_LIMIT_PWM:
        return None
    for pos, edge in enumerate(_SIX_POS_EDGES):
        if pwm < edge:
            return pos
    return 5


@dataclass
class RcInput:
    """Receiver values plus GCS overrides, per channel (1-based), on simulated time (us)."""

    #: channel -> (override PWM, time it was received in us)
    overrides: dict[int, tuple[int, int]] = field(default_factory=dict)

    def set_override(self, channel: int, pwm: int, now_us: int) -> None:
        """One RC_CHANNELS_OVERRIDE field; 0 releases the channel (ArduPilot's clear)."""
        if pwm == 0:
            self.overrides.pop(channel, None)
        else:
            self.overrides[channel] = (int(pwm), int(now_us))

    def pwm(self, channel: int, params, now_us: int) -> int:
        """The PWM (us) channel ``channel`` reads now (override while valid, else receiver)."""
        ov = self.overrides.get(channel)
        if ov is not None and _override_valid(ov[1], params, now_us):
            return ov[0]
        if 1 <= channel <= len(SITL_RC_DEFAULTS):
            return int(params.get(_RCIN_NAMES[channel], SITL_RC_DEFAULTS[channel - 1]))
        return 0

    def all_pwm(self, params, now_us: int, count: int = 8) -> list[int]:
        return [self.pwm(c, params, now_us) for c in range(1, count + 1)]


def _override_valid(received_us: int, params, now_us: int) -> bool:
    """RC_Channel::has_override: RC_OVERRIDE_TIME s, 0 = overrides off, < 0 = forever."""
    timeout_s = float(params.get("RC_OVERRIDE_TIME", 3.0))
    if timeout_s < 0.0:
        return True
    if timeout_s == 0.0:
        return False
    return now_us - received_us < timeout_s * 1e6


def decode_override(msg) -> list[tuple[int, int]]:
    """(channel, PWM) pairs an RC_CHANNELS_OVERRIDE asks for, as ArduPilot reads it.

    Channels 1-8: UINT16_MAX means "ignore", 0 releases. Channels 9-16: 0 and UINT16_MAX
    ignore, UINT16_MAX - 1 releases.
    """
    out = []
    for ch in range(1, 17):
        v = int(getattr(msg, f"chan{ch}_raw", 0))
        if ch <= 8:
            if v != UINT16_MAX:
                out.append((ch, v))
        elif v not in (0, UINT16_MAX):
            out.append((ch, 0 if v == UINT16_MAX - 1 else v))
    return out


@dataclass
class ModeSwitch:
    """RC_Channel's switch_state for the flight-mode channel."""

    current: int = -1          # established position, -1 = none yet (after reset)
    debounce: int = -1         # candidate position
    edge_us: int = 0           # when the candidate was first seen

    def reset(self) -> None:
        """RC_Channel::reset_mode_switch (boot): the next stable reading sets the mode."""
        self.current = -1
        self.debounce = -1

    def settle(self, position: int) -> None:
        """Take ``position`` as already established (no mode change for it)."""
        self.current = self.debounce = position

    def update(self, position: int | None, now_us: int) -> int | None:
        """One read_6pos_switch; the new position once it has held for 200 ms, else None."""
        if position is None:
            return None
        if position == self.current:
            self.debounce = position
            return None
        if position != self.debounce:
            self.debounce = position
            self.edge_us = now_us
            return None
        if now_us - self.edge_us >= SWITCH_DEBOUNCE_US:
            self.current = position
            return position
        return None
