"""The pure pieces of the flight link: parameter bits, the mode table, TIMESYNC arithmetic, the sender clock."""

from __future__ import annotations

import math
import struct

import pytest
from pymavlink.dialects.v20 import all as mavlink

from aet_rt.devices.flight_modes import (
    ARDUPILOT_MODES,
    PX4_MODES,
    FlightMode,
    UnsupportedAutopilot,
    custom_mode_value,
    is_mode,
    mode_name,
    set_mode_params,
)
from aet_rt.devices.flight_odometry import SenderClock
from aet_rt.devices.flight_params import (
    ParamEncoding,
    ParamType,
    ParamValueError,
    decode_param,
    encode_bits,
    param_set_message,
    param_value_message,
    value_bits,
)
from aet_rt.devices.flight_telemetry import battery
from aet_rt.devices.flight_timesync import TimesyncEstimator
from protocols.mavlink import MavlinkCodec


def _wire(msg: object) -> object:
    (decoded,) = MavlinkCodec(2, 2).feed(MavlinkCodec(1, 1).encode(msg))
    return decoded


@pytest.mark.parametrize("value", [0, 1, -1, 4001, 2139095041, -4194305, 2**31 - 1, -(2**31)])
def test_bytewise_int32_survives_the_wire_bit_for_bit(value: int) -> None:
    # 2139095041 and -4194305 are signalling-NaN patterns: a float round trip would quiet them
    msg = _wire(param_set_message((1, 1), "SYS_AUTOSTART", value, ParamType.INT32, ParamEncoding.BYTEWISE))
    assert value_bits(msg) == struct.pack("<i", value)
    pv = _wire(param_value_message("SYS_AUTOSTART", value, ParamType.INT32, 3, 9, ParamEncoding.BYTEWISE))
    assert decode_param(pv, ParamEncoding.BYTEWISE).value == value


def test_c_cast_and_small_types() -> None:
    assert encode_bits("X", 9, ParamType.INT32, ParamEncoding.C_CAST) == struct.pack("<f", 9.0)
    assert encode_bits("X", -3, ParamType.INT8, ParamEncoding.BYTEWISE) == b"\xfd\x00\x00\x00"
    assert encode_bits("X", 1.25, ParamType.REAL32, ParamEncoding.BYTEWISE) == struct.pack("<f", 1.25)
    pv = _wire(param_value_message("GUID_OPTIONS", 8, ParamType.INT32, 0, 1, ParamEncoding.C_CAST))
    assert pv.param_value == 8.0  # pymavlink sees the number itself
    assert decode_param(pv, ParamEncoding.C_CAST).value == 8


def test_bad_param_values_are_refused_by_name() -> None:
    with pytest.raises(ParamValueError, match="out of range"):
        encode_bits("BAT1_N_CELLS", 300, ParamType.INT8, ParamEncoding.BYTEWISE)
    with pytest.raises(ParamValueError, match="integer"):
        encode_bits("SYS_AUTOSTART", 1.5, ParamType.INT32, ParamEncoding.BYTEWISE)
    with pytest.raises(ParamValueError, match="4-byte"):
        encode_bits("X", 1, ParamType.INT64, ParamEncoding.BYTEWISE)
    with pytest.raises(ParamValueError, match=r"1\.\.16"):
        param_set_message((1, 1), "A_NAME_LONGER_THAN_16", 1.0, ParamType.REAL32, ParamEncoding.BYTEWISE)


def test_mode_table_is_complete_and_agrees_with_the_firmware_numbers() -> None:
    assert set(PX4_MODES) == set(ARDUPILOT_MODES) == set(FlightMode)
    px4, ardu = mavlink.MAV_AUTOPILOT_PX4, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert custom_mode_value(FlightMode.OFFBOARD, px4) == 393216  # PX4 OFFBOARD as its HEARTBEAT reports it
    assert custom_mode_value(FlightMode.HOLD, px4) == 4 << 16 | 3 << 24
    assert set_mode_params(FlightMode.OFFBOARD, ardu).custom_mode == 4  # COPTER_MODE_GUIDED
    assert set_mode_params(FlightMode.OFFBOARD_NOGPS, ardu).custom_mode == 20
    flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert mode_name(px4, flags, 393216) == "OFFBOARD"
    assert mode_name(px4, flags, 4 << 16 | 6 << 24) == "AUTO.LAND"
    assert mode_name(ardu, flags, 9) == "LAND"
    assert is_mode(FlightMode.LAND, px4, flags, 4 << 16 | 6 << 24)
    assert not is_mode(FlightMode.RTL, px4, flags, 4 << 16 | 6 << 24)
    with pytest.raises(UnsupportedAutopilot):
        set_mode_params(FlightMode.LAND, mavlink.MAV_AUTOPILOT_GENERIC)


def test_timesync_offset_from_the_lowest_rtt_sample() -> None:
    est = TimesyncEstimator()
    _, ts_a = est.request(1_000_000_000)
    _, ts_b = est.request(2_000_000_000)
    # board clock = ours + 5 s; answer A took 40 ms asymmetrically (30 out, 10 back), B took 2 ms symmetric
    est.on_answer(ts_a + 30_000_000 + 5_000_000_000, ts_a, ts_a + 40_000_000)
    est.on_answer(ts_b + 1_000_000 + 5_000_000_000, ts_b, ts_b + 2_000_000)
    assert est.offset_s == pytest.approx(5.0, abs=1e-9)
    assert est.on_answer(123, 999, 2_100_000_000) is None and est.rejected == 1  # not our request


def test_sender_clock_shared_and_foreign() -> None:
    shared = SenderClock()
    assert shared.to_local(99.985, 100.0) == 99.985 and shared.shared
    foreign = SenderClock()
    assert foreign.to_local(5000.0, 100.02) == pytest.approx(100.02, abs=1e-9) and foreign.shared is False
    # arrives with the same receive time but 10 ms fresher: it becomes the least-delayed reference
    assert foreign.to_local(5000.01, 100.02) == pytest.approx(100.02, abs=1e-9)
    assert foreign.to_local(5000.02, 100.05) == pytest.approx(100.03 + 1e-4 * 0.03, abs=1e-9)  # slow rise


def test_battery_unknown_fields_are_nan() -> None:
    mav = mavlink.MAVLink(None, 1, 1)
    msg = mav.sys_status_encode(0, 0, 0, 0, 0xFFFF, -1, -1, 0, 0, 0, 0, 0, 0)
    b = battery(msg)
    assert math.isnan(b.voltage_v) and math.isnan(b.current_a) and math.isnan(b.remaining)


def test_scaled_imu_scalar_path_equals_the_array_form_bit_for_bit() -> None:
    import random

    import numpy as np

    from aet_rt.devices import flight_telemetry as telem
    from aet_rt.devices.frames import frd_to_flu

    rng = random.Random(9)
    for _ in range(500):
        v = [rng.randint(-32768, 32767) for _ in range(9)]
        msg = mavlink.MAVLink_scaled_imu_message(rng.randint(0, 2**31), *v, 0)
        got = telem.imu_from_scaled(msg)
        # the array form it replaced
        accel = np.array([msg.xacc, msg.yacc, msg.zacc], dtype=np.float64) * telem.MG_TO_M_S2
        gyro = np.array([msg.xgyro, msg.ygyro, msg.zgyro], dtype=np.float64) * telem.MRAD_TO_RAD
        assert np.array_equal(got.accel_m_s2, frd_to_flu(accel)) and np.array_equal(got.gyro_rad_s, frd_to_flu(gyro))
