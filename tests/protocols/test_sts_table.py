"""The STS memory table, sign-magnitude coding, unit conversion and the register-level encoders."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocols.errors import EncodeError
from protocols.sts import (
    BY_ADDRESS,
    REGISTERS,
    SPEED_UNIT_COARSE,
    Access,
    Area,
    HostParser,
    ServoRegister,
    Unit,
    decode_raw,
    decode_registers,
    decode_registers_raw,
    decode_sign_magnitude,
    decode_value,
    encode_block,
    encode_raw,
    encode_sign_magnitude,
    encode_value,
    from_si,
    read,
    read_registers,
    reg_write_register,
    register,
    register_at,
    register_span,
    sync_read,
    sync_read_registers,
    sync_write_block,
    sync_write_registers,
    to_si,
    write_register,
    write_registers,
)

STEP = 2 * math.pi / 4096

# PROTOCOLS.md §1 memory table: (address, size, sign bit) of every row.
DOCUMENTED = [
    (0, 1, None), (1, 1, None), (3, 1, None), (4, 1, None), (5, 1, None), (6, 1, None), (7, 1, None),
    (8, 1, None), (9, 2, None), (11, 2, None), (13, 1, None), (14, 1, None), (15, 1, None), (16, 2, None),
    (18, 1, None), (19, 1, None), (20, 1, None), (21, 1, None), (22, 1, None), (23, 1, None), (24, 1, None),
    (26, 1, None), (27, 1, None), (28, 2, None), (31, 2, 11), (33, 1, None), (34, 1, None), (35, 1, None),
    (36, 1, None), (37, 1, None), (39, 1, None), (40, 1, None), (41, 1, None), (42, 2, 15), (44, 2, 10),
    (46, 2, 15), (48, 2, None), (55, 1, None), (56, 2, 15), (58, 2, 15), (60, 2, 10), (62, 1, None),
    (63, 1, None), (64, 1, None), (65, 1, None), (66, 1, None), (67, 2, None), (69, 2, None),
]  # fmt: skip
READ_ONLY = {0, 1, 3, 4, 56, 58, 60, 62, 63, 64, 65, 66, 67, 69}

# Deterministic examples, no deadline: the suite runs on a loaded 2-core machine.
FIXED = settings(deadline=None, derandomize=True, database=None, max_examples=300)


@pytest.mark.parametrize(("address", "size", "sign"), DOCUMENTED)
def test_every_documented_register_is_in_the_table(address: int, size: int, sign: int | None) -> None:
    reg = register_at(address)
    assert reg is not None, address
    assert reg.size == size
    if sign is not None:
        assert reg.sign_bit == sign
    assert reg.area is (Area.EEPROM if address < 40 else Area.RAM)
    assert (reg.access is Access.RO) == (address in READ_ONLY)
    assert register(reg.name) is reg


def test_table_is_consistent() -> None:
    addresses = [r.address for r in REGISTERS]
    assert addresses == sorted(addresses)
    for a, b in itertools.pairwise(REGISTERS):
        assert a.end <= b.address, (a.name, b.name)
    assert len({r.name for r in REGISTERS}) == len(REGISTERS) == len(BY_ADDRESS)
    for reg in REGISTERS:
        assert reg.raw_min <= reg.raw_max
        assert reg.raw_max < 1 << (8 * reg.size)
        if reg.sign_bit is not None:
            assert reg.raw_max < 1 << reg.sign_bit and reg.raw_min == -reg.raw_max
    with pytest.raises(EncodeError) as info:
        register("goal_velocity")
    assert info.value.argument == "register"
    assert register_at(2) is not None and register_at(50) is None


def test_sign_magnitude_documented_vector() -> None:
    assert encode_sign_magnitude(-100, 15) == 0x8064
    assert decode_sign_magnitude(0x8064, 15) == -100
    assert encode_sign_magnitude(-1, 10) == 0x401
    with pytest.raises(EncodeError):
        encode_sign_magnitude(1 << 15, 15)


@FIXED
@given(st.sampled_from([10, 11, 15]), st.data())
def test_sign_magnitude_round_trip(bit: int, data: st.DataObject) -> None:
    value = data.draw(st.integers(-(1 << bit) + 1, (1 << bit) - 1))
    encoded = encode_sign_magnitude(value, bit)
    assert 0 <= encoded < 1 << (bit + 1)
    assert decode_sign_magnitude(encoded, bit) == value
    assert (encoded >> bit) == (value < 0)


def test_units() -> None:
    assert to_si(register("present_position"), 4096) == pytest.approx(2 * math.pi)
    assert to_si(register("present_speed"), -4096) == pytest.approx(-2 * math.pi)
    assert to_si(register("present_speed"), 1, SPEED_UNIT_COARSE) == pytest.approx(50 * STEP)
    assert to_si(register("present_voltage"), 121) == pytest.approx(12.1)
    assert to_si(register("present_temperature"), 30) == 30
    assert to_si(register("present_current"), 100) == pytest.approx(0.65)
    assert to_si(register("present_load"), -500) == pytest.approx(-0.5)
    assert to_si(register("acceleration"), 1) == pytest.approx(100 * STEP)
    assert to_si(register("return_delay"), 250) == pytest.approx(500e-6)
    assert to_si(register("protection_time"), 200) == pytest.approx(2.0)
    assert to_si(register("baud_rate"), 0) == 1_000_000 and to_si(register("baud_rate"), 7) == 38_400
    assert from_si(register("baud_rate"), 115_200) == 4
    assert to_si(register("mode"), 3) == 3
    assert from_si(register("goal_speed"), 1000 * STEP) == 1000
    assert from_si(register("goal_speed"), 1000 * STEP, SPEED_UNIT_COARSE) == 20


def _in_range(reg: ServoRegister) -> st.SearchStrategy[int]:
    return st.integers(reg.raw_min, reg.raw_max)


@FIXED
@given(st.sampled_from(REGISTERS), st.data())
def test_every_register_round_trips(reg: ServoRegister, data: st.DataObject) -> None:
    raw = data.draw(_in_range(reg))
    encoded = encode_raw(reg, raw)
    assert len(encoded) == reg.size
    assert decode_raw(reg, encoded) == raw
    value = to_si(reg, raw)
    if reg.unit is not Unit.BAUD:
        assert from_si(reg, value) == raw
        assert decode_value(reg.name, encode_value(reg.name, value)) == pytest.approx(value)
    assert decode_registers_raw(reg.address, encoded) == {reg.name: raw}
    if reg.writable:
        (packet,) = HostParser().feed(write_register(9, reg.name, value))
        assert packet.servo_id == 9 and packet.params[0] == reg.address
        assert decode_registers_raw(reg.address, packet.params[1:]) == {reg.name: raw}
    else:
        with pytest.raises(EncodeError) as info:
            write_register(9, reg.name, value)
        assert info.value.argument == "register"


@FIXED
@given(st.sampled_from([r for r in REGISTERS if r.unit is not Unit.BAUD]), st.data())
def test_out_of_range_values_are_refused(reg: ServoRegister, data: st.DataObject) -> None:
    above = data.draw(st.integers(reg.raw_max + 1, reg.raw_max + 70000))
    below = data.draw(st.integers(reg.raw_min - 70000, reg.raw_min - 1))
    for raw in (above, below):
        with pytest.raises(EncodeError) as info:
            encode_raw(reg, raw)
        assert info.value.argument == reg.name
        with pytest.raises(EncodeError):
            from_si(reg, raw * (to_si(reg, 1) if reg.unit is not Unit.RAW else 1))


def test_bad_values_are_refused() -> None:
    for value in (math.nan, math.inf, "1", True):
        with pytest.raises(EncodeError) as info:
            encode_value("goal_speed", value)  # type: ignore[arg-type]
        assert info.value.argument == "goal_speed"
    with pytest.raises(EncodeError):
        encode_value("mode", 1.5)
    with pytest.raises(EncodeError):
        encode_value("baud_rate", 9600)
    with pytest.raises(EncodeError):
        write_register(1, "no_such_register", 0)


def test_register_helpers_match_reference_vectors() -> None:
    goal = {i + 1: s * STEP for i, s in enumerate((2048, 1024, 3072, 0, 4095, 2000))}
    assert sync_write_registers("goal_position", goal) == bytes.fromhex(
        "FF FF FE 16 83 2A 02 01 00 08 02 00 04 03 00 0C 04 00 00 05 FF 0F 06 D0 07 2A"
    )
    block = {"goal_position": 2048 * STEP, "goal_time": 0, "goal_speed": 1000 * STEP}
    assert sync_write_block({i: block for i in (1, 2, 3, 4)}) == bytes.fromhex(
        "FF FF FE 20 83 2A 06 01 00 08 00 00 E8 03 02 00 08 00 00 E8 03 03 00 08 00 00 E8 03 04 00 08 00 00 E8 03 58"
    )
    assert write_register(1, "goal_position", -100 * STEP) == bytes.fromhex("FF FF 01 05 03 2A 64 80 E8")
    assert sync_read_registers([1, 2], "present_position", "present_temperature") == sync_read(56, 8, [1, 2])
    assert read_registers(1, "present_position") == read(1, 56, 2)
    assert register_span("present_position", "present_load") == (56, 6)
    assert reg_write_register(1, "goal_speed", 0.0)[4] == 0x04
    assert write_registers(1, block)[5:7] == bytes((42, 0))


def test_register_helpers_refuse_bad_requests() -> None:
    cases = [
        (lambda: encode_block({"goal_position": 0, "goal_speed": 0}), "values"),
        (lambda: encode_block({}), "values"),
        (lambda: sync_write_registers("present_position", {1: 0}), "register"),
        (lambda: sync_write_registers("goal_speed", {1: 1e9}), "goal_speed"),
        (lambda: sync_write_registers("goal_speed", {255: 0}), "data"),
        (lambda: sync_write_block({1: {"goal_speed": 0}, 2: {"goal_time": 0}}), "values"),
        (lambda: register_span("present_load", "present_position"), "last"),
        (lambda: decode_value("present_position", b"\x00"), "data"),
    ]
    for call, argument in cases:
        with pytest.raises(EncodeError) as info:
            call()
        assert info.value.argument == argument


def test_decode_registers_names_only_whole_registers() -> None:
    data = bytes.fromhex("00 08 00 00 00 00 79 1E")
    assert set(decode_registers(56, data)) == {
        "present_position",
        "present_speed",
        "present_load",
        "present_voltage",
        "present_temperature",
    }
    assert set(decode_registers(57, data)) == {
        "present_speed",
        "present_load",
        "present_voltage",
        "present_temperature",
        "async_write_flag",
    }
    assert decode_registers(50, b"\x00") == {}
