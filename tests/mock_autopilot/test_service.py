"""Bench commands answered as ArduCopter 4.7 SITL answered them (one probe script run against both,
2026-12-22; mock_autopilot/service.py): calibration, motor test, flight termination, reboot."""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as m

from tests.mock_autopilot.conftest import airborne

CAL, MOTOR_TEST = m.MAV_CMD_PREFLIGHT_CALIBRATION, m.MAV_CMD_DO_MOTOR_TEST


def _servos(gcs, seconds: float) -> list[tuple[int, ...]]:
    return [(x.servo1_raw, x.servo2_raw, x.servo3_raw, x.servo4_raw) for x in gcs.step(seconds)
            if x.get_type() == "SERVO_OUTPUT_RAW"]


def test_preflight_calibration_on_the_ground_and_refused_armed(gcs):
    gcs.step(2.5)
    assert gcs.command(CAL, 1).result == m.MAV_RESULT_ACCEPTED             # gyro
    assert gcs.command(CAL, 0, 0, 1).result == m.MAV_RESULT_ACCEPTED       # baro
    assert "Barometer calibration complete" in gcs.texts()
    assert gcs.command(CAL, 0, 0, 0, 0, 4).result == m.MAV_RESULT_ACCEPTED  # simple accel
    assert gcs.command(CAL, 0, 0, 0, 0, 2).result == m.MAV_RESULT_TEMPORARILY_REJECTED  # level
    assert gcs.command(CAL).result == m.MAV_RESULT_UNSUPPORTED
    airborne(gcs, 5.0)
    assert gcs.command(CAL, 1).result == m.MAV_RESULT_FAILED
    assert "Disarm to allow calibration" in gcs.texts()


def test_motor_test_spins_one_motor_in_test_order_then_disarms(gcs):
    gcs.step(2.5)
    gcs.set_interval(m.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 5)
    assert gcs.command(MOTOR_TEST, 2, 0, 20, 2, 1).result == m.MAV_RESULT_ACCEPTED  # test 2 = motor 4 (X)
    assert "starting motor test" in gcs.texts()
    spinning = _servos(gcs, 1.0)
    assert spinning[-1] == (1000, 1000, 1000, 1200)
    assert gcs.last("HEARTBEAT").base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED       # armed for the test
    after = _servos(gcs, 1.5)
    assert after[-1] == (1000, 1000, 1000, 1000) and "finished motor test" in gcs.texts()
    assert not gcs.last("HEARTBEAT").base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED
    assert gcs.command(MOTOR_TEST, 1, 1, 1300, 1, 1).result == m.MAV_RESULT_ACCEPTED  # a PWM, motor 1
    assert _servos(gcs, 0.5)[-1] == (1300, 1000, 1000, 1000)


def test_motor_test_calibration_reboot_refused_in_the_air_and_termination_drops(gcs):
    airborne(gcs, 5.0)
    assert gcs.command(MOTOR_TEST, 1, 0, 20, 2, 1).result == m.MAV_RESULT_FAILED
    assert "Motor Test: vehicle not landed" in gcs.texts()
    assert gcs.command(m.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1).result == m.MAV_RESULT_FAILED
    assert gcs.command(m.MAV_CMD_DO_FLIGHTTERMINATION, 0).result == m.MAV_RESULT_FAILED
    assert gcs.command(m.MAV_CMD_DO_FLIGHTTERMINATION, 1).result == m.MAV_RESULT_ACCEPTED
    gcs.step(0.5)
    assert not gcs.last("HEARTBEAT").base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED
    gcs.step(2.0)
    assert gcs.last("LOCAL_POSITION_NED").z > -0.5  # it fell
    hit = [t for t in gcs.texts() if t.startswith("SIM Hit ground at ")]
    assert len(hit) == 1 and 8.5 < float(hit[0].split()[4]) < 9.8  # SITL: 9.114562 m/s from 5 m
