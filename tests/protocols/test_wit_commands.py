"""WitMotion host → IMU commands: encoders, refusals, the unlock/save sequence and the CommandParser."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from protocols.errors import EncodeError
from protocols.stream import Located, Skipped, Truncated
from protocols.witmotion import (
    BaudRate,
    Calibration,
    CommandParser,
    FrameType,
    Orientation,
    OutputRate,
    Register,
    RegisterWrite,
    configure_sequence,
    content_mask,
    encode_baud,
    encode_calibration,
    encode_command,
    encode_content,
    encode_device_address,
    encode_orientation,
    encode_output_rate,
    encode_read_registers,
    encode_restart,
    encode_save,
    encode_unlock,
)


def test_reference_commands() -> None:
    assert encode_output_rate(100) == bytes.fromhex("FF AA 03 09 00")
    assert encode_unlock() == bytes.fromhex("FF AA 69 88 B5")
    assert encode_save() == bytes.fromhex("FF AA 00 00 00")
    assert CommandParser().feed(bytes.fromhex("FF AA 03 09 00")) == [RegisterWrite(Register.RRATE, OutputRate.HZ_100)]


@pytest.mark.parametrize(
    ("hz", "code"),
    [(0.2, 1), (0.5, 2), (1, 3), (2, 4), (5, 5), (10, 6), (20, 7), (50, 8), (100, 9), (125, 10), (200, 11)],
)
def test_output_rates(hz: float, code: int) -> None:
    assert encode_output_rate(hz) == bytes((0xFF, 0xAA, 0x03, code, 0x00))


def test_output_rate_special_codes_and_refusals() -> None:
    assert encode_output_rate(OutputRate.SINGLE)[3] == 0x0C
    assert encode_output_rate(OutputRate.OFF)[3] == 0x0D
    for bad in (150, 0, -10, float("nan"), 1000):
        with pytest.raises(EncodeError) as err:
            encode_output_rate(bad)
        assert err.value.argument == "hz"


def test_baud_rates() -> None:
    assert encode_baud(9600) == bytes.fromhex("FF AA 04 02 00")
    assert encode_baud(115200) == bytes.fromhex("FF AA 04 06 00")
    assert encode_baud(921600) == bytes.fromhex("FF AA 04 09 00")
    assert encode_baud(BaudRate.B230400)[3] == 0x07
    assert BaudRate.B460800.bits_per_second == 460800
    with pytest.raises(EncodeError) as err:
        encode_baud(250000)
    assert err.value.argument == "baud"


def test_content_mask() -> None:
    default = {FrameType.ACCELERATION, FrameType.ANGULAR_RATE, FrameType.ANGLE, FrameType.MAGNETIC}
    assert content_mask(default) == 0x1E
    assert encode_content({FrameType.QUATERNION, FrameType.TIME}) == bytes.fromhex("FF AA 02 01 02")
    with pytest.raises(EncodeError):
        encode_content(set())
    with pytest.raises(EncodeError) as err:
        encode_content({FrameType.REGISTER_VALUE})
    assert err.value.argument == "types"


def test_calibration_orientation_address_read() -> None:
    assert encode_calibration(Calibration.GYRO_ACC) == bytes.fromhex("FF AA 01 01 00")
    assert encode_calibration(Calibration.MAGNETIC_MIN_MAX) == bytes.fromhex("FF AA 01 07 00")
    assert encode_calibration(Calibration.NORMAL) == bytes.fromhex("FF AA 01 00 00")
    assert encode_orientation(Orientation.VERTICAL) == bytes.fromhex("FF AA 23 01 00")
    assert encode_orientation(Orientation.HORIZONTAL) == bytes.fromhex("FF AA 23 00 00")
    assert encode_device_address(0x51) == bytes.fromhex("FF AA 1A 51 00")
    assert encode_read_registers(0x34) == bytes.fromhex("FF AA 27 34 00")
    assert encode_restart() == bytes.fromhex("FF AA 00 FF 00")
    with pytest.raises(EncodeError):
        encode_calibration(3)  # type: ignore[arg-type]
    with pytest.raises(EncodeError) as err:
        encode_device_address(0x80)
    assert err.value.argument == "address"
    with pytest.raises(EncodeError):
        encode_read_registers(0x8E)


def test_generic_write_refusals() -> None:
    assert encode_command(0x05, -2) == bytes.fromhex("FF AA 05 FE FF")
    with pytest.raises(EncodeError) as err:
        encode_command(0x90, 0)
    assert err.value.argument == "register"
    with pytest.raises(EncodeError) as err:
        encode_command(0x05, 0x10000)
    assert err.value.argument == "value"


def test_configure_sequence() -> None:
    seq = configure_sequence(encode_output_rate(200))
    assert seq == [bytes.fromhex("FF AA 69 88 B5"), bytes.fromhex("FF AA 03 0B 00"), bytes.fromhex("FF AA 00 00 00")]
    with pytest.raises(EncodeError):
        configure_sequence(b"\xff\xaa\x03")


def test_command_parser_with_garbage_splits_and_truncation() -> None:
    data = b"".join(configure_sequence(encode_baud(230400))) + encode_read_registers(0x3D)
    noisy = b"\x00\xff" + data[:5] + b"\xaa\xff" + data[5:] + b"\xff\xaa\x69"
    expected = [
        RegisterWrite(Register.KEY, 0xB588),
        RegisterWrite(Register.BAUD, 7),
        RegisterWrite(Register.SAVE, 0),
        RegisterWrite(Register.READADDR, 0x3D),
    ]
    for step in (len(noisy), 1, 3):
        parser = CommandParser()
        got: list[RegisterWrite] = []
        for i in range(0, len(noisy), step):
            got += parser.feed(noisy[i : i + step])
        tail = parser.flush()
        assert got == expected
        assert tail == [Truncated(len(noisy) - 3, b"\xff\xaa\x69")]
        assert parser.counters.bytes_skipped == 4
        assert parser.counters.frames == 4


def test_command_parser_events_and_bad_register() -> None:
    parser = CommandParser()
    events = parser.feed_events(b"\xff\xaa\xf0\x00\x00" + encode_save())
    assert events[0] == Skipped(0, b"\xff\xaa\xf0\x00\x00")
    assert isinstance(events[1], Located) and events[1].offset == 5 and events[1].frame.name == "SAVE"


@given(st.integers(0, 0x8F), st.integers(0, 0xFFFF))
def test_command_round_trip(register: int, value: int) -> None:
    wire = encode_command(register, value)
    assert CommandParser().feed(wire) == [RegisterWrite(register, value)]
    assert RegisterWrite(register, value).encode() == wire


def test_calibration_sequences_follow_the_sdk() -> None:
    from protocols.witmotion import (
        accel_calibration_start,
        accel_calibration_stop,
        mag_calibration_start,
        mag_calibration_stop,
    )

    unlock = bytes.fromhex("FF AA 69 88 B5")
    assert accel_calibration_start() == [unlock, bytes.fromhex("FF AA 01 01 00")]
    assert accel_calibration_stop() == [bytes.fromhex("FF AA 01 00 00"), bytes.fromhex("FF AA 00 00 00")]
    assert mag_calibration_start() == [unlock, bytes.fromhex("FF AA 01 07 00")]
    assert mag_calibration_stop() == [unlock, bytes.fromhex("FF AA 01 00 00")]
