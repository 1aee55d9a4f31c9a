"""WitMotion Modbus-RTU: CRC, the reference vectors both ways, register decoding and ModbusParser."""

from __future__ import annotations

import itertools
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocols.errors import DecodeError, EncodeError
from protocols.stream import ChecksumMismatch, Located, Skipped, Truncated
from protocols.witmotion import (
    ExceptionResponse,
    ModbusParser,
    ReadRequest,
    ReadResponse,
    WriteRequest,
    WriteResponse,
    crc16_modbus,
    decode_registers,
    decode_request,
    decode_response,
)
from protocols.witmotion.modbus import encode_save, encode_unlock
from tests.external import require_module

READ = bytes.fromhex("50 03 00 34 00 0C 09 80")
UNLOCK = bytes.fromhex("50 06 00 69 B5 88 22 A1")
SAVE = bytes.fromhex("50 06 00 00 00 00 84 4B")
SET_ADDRESS = bytes.fromhex("50 06 00 1A 00 51 64 70")
REPLY = bytes.fromhex("51 03 18 04 00 FE 00 08 00 06 66 FC CD 00 01 00 64 FF 38 01 2C 40 00 E0 00 7F FF 92 E1")
REPLY_VALUES = (1024, -512, 2048, 1638, -819, 1, 100, -200, 300, 16384, -8192, 32767)


def _bitwise_crc(data: bytes) -> int:
    crc = 0xFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ (0xA001 if crc & 1 else 0)
    return crc


def test_crc_check_value_and_bitwise_agreement() -> None:
    assert crc16_modbus(b"123456789") == 0x4B37  # the catalogued check value of CRC-16/MODBUS
    rng = random.Random(5)
    for _ in range(50):
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 40)))
        assert crc16_modbus(data) == _bitwise_crc(data)


def test_request_vectors_encode() -> None:
    assert ReadRequest(0x50, 0x34, 12).encode() == READ
    assert encode_unlock() == UNLOCK == WriteRequest(0x50, 0x69, 0xB588).encode()
    assert encode_save() == SAVE
    assert WriteRequest(0x50, 0x1A, 0x51).encode() == SET_ADDRESS


def test_request_vectors_decode() -> None:
    assert decode_request(READ) == ReadRequest(0x50, 0x34, 12)
    assert decode_request(UNLOCK) == WriteRequest(0x50, 0x69, 0xB588)
    assert decode_request(SET_ADDRESS) == WriteRequest(0x50, 0x1A, 0x51)
    with pytest.raises(DecodeError):
        decode_request(READ[:-1] + b"\x00")


def test_reply_vector_both_ways() -> None:
    response = decode_response(REPLY, ReadRequest(0x51, 0x34, 12))
    assert response == ReadResponse(0x51, REPLY_VALUES, start=0x34)
    assert response.encode() == REPLY
    values = response.decoded()
    assert (values["acc_x_g"], values["acc_y_g"], values["acc_z_g"]) == (0.5, -0.25, 1.0)
    assert (values["gyro_x_dps"], values["gyro_y_dps"], values["gyro_z_dps"]) == pytest.approx(
        (99.9756, -49.9878, 0.0610), abs=1e-4
    )
    assert (values["mag_x_lsb"], values["mag_y_lsb"], values["mag_z_lsb"]) == (100, -200, 300)
    assert (values["roll_deg"], values["pitch_deg"], values["yaw_deg"]) == pytest.approx((90, -45, 179.9945), abs=1e-4)
    with pytest.raises(DecodeError, match="start register"):
        decode_response(REPLY).decoded()


def test_register_decoding_of_temperature_and_quaternion() -> None:
    assert decode_registers(0x40, (2512,)) == {"temperature_c": 25.12}
    q = decode_registers(0x51, (16384, -16384, 8192, -8192))
    assert q == {"q_w": 0.5, "q_x": -0.5, "q_y": 0.25, "q_z": -0.25}
    assert decode_registers(0x3F, (16384, 2500, 0)) == {"yaw_deg": 90.0, "temperature_c": 25.0}
    with pytest.raises(DecodeError):
        decode_registers(0x8E, (0, 0, 0))


def test_exception_and_write_echo() -> None:
    exc = ExceptionResponse(0x50, 0x03, 0x02)
    wire = exc.encode()
    assert wire[:3] == b"\x50\x83\x02" and len(wire) == 5
    assert decode_response(wire) == exc
    assert decode_response(UNLOCK) == WriteResponse(0x50, 0x69, 0xB588)


def test_encoders_refuse_bad_arguments() -> None:
    for bad, arg in (
        (lambda: ReadRequest(0x00, 0x34, 1).encode(), "address"),
        (lambda: ReadRequest(0x50, 0x34, 0).encode(), "count"),
        (lambda: ReadRequest(0x50, 0x8F, 2).encode(), "count"),
        (lambda: ReadRequest(0x50, 0x90, 1).encode(), "start"),
        (lambda: WriteRequest(0x50, 0x03, 0x10000).encode(), "value"),
        (lambda: ReadResponse(0x50, ()).encode(), "values"),
    ):
        with pytest.raises(EncodeError) as err:
            bad()
        assert err.value.argument == arg


def _wire(requests: list[ReadRequest]) -> tuple[bytes, list[object]]:
    data = bytearray()
    frames: list[object] = []
    for r in requests:
        values = tuple(range(-r.count, r.count * 2, 2))[: r.count]
        resp = ReadResponse(r.address, values, start=r.start)
        data += r.encode() + resp.encode()
        frames += [r, resp]
    return bytes(data), frames


WIRE, WIRE_FRAMES = _wire([ReadRequest(0x50 + k % 3, 0x34, 12) for k in range(6)] + [ReadRequest(0x50, 0x40, 1)])


@pytest.mark.parametrize("step", [len(WIRE), 1, 2, 7, 29])
def test_wire_sniffer_every_chunking(step: int) -> None:
    parser = ModbusParser()
    got: list[object] = []
    for i in range(0, len(WIRE), step):
        got += parser.feed(WIRE[i : i + step])
    assert parser.flush() == []
    assert got == WIRE_FRAMES
    assert parser.counters.bytes_skipped == 0 and parser.counters.checksum_errors == 0


@pytest.mark.parametrize("cut", range(1, 45))
def test_split_at_every_byte(cut: int) -> None:
    parser = ModbusParser()
    assert parser.feed(WIRE[:cut]) + parser.feed(WIRE[cut:]) == WIRE_FRAMES


def test_host_and_bus_directions() -> None:
    host = ModbusParser("host")
    assert host.feed(READ + UNLOCK) == [ReadRequest(0x50, 0x34, 12), WriteRequest(0x50, 0x69, 0xB588)]
    bus = ModbusParser("bus")
    bus.expect(ReadRequest(0x51, 0x34, 12))
    got = bus.feed(REPLY + UNLOCK + ExceptionResponse(0x50, 6, 3).encode())
    assert got == [
        ReadResponse(0x51, REPLY_VALUES, start=0x34),
        WriteResponse(0x50, 0x69, 0xB588),
        ExceptionResponse(0x50, 6, 3),
    ]
    assert ModbusParser("bus").feed(REPLY) == [ReadResponse(0x51, REPLY_VALUES)]  # no request: start unknown


def test_bus_direction_counts_local_echo() -> None:
    bus = ModbusParser("bus")
    assert bus.feed(ReadRequest(0x51, 0x34, 12).encode() + REPLY) == [
        ReadRequest(0x51, 0x34, 12),
        ReadResponse(0x51, REPLY_VALUES, start=0x34),
    ]
    assert bus.counters.echoes == 1


def test_sniffer_tells_write_request_from_echo() -> None:
    got = ModbusParser().feed(UNLOCK + UNLOCK + SAVE + SAVE)
    assert got == [
        WriteRequest(0x50, 0x69, 0xB588),
        WriteResponse(0x50, 0x69, 0xB588),
        WriteRequest(0x50, 0, 0),
        WriteResponse(0x50, 0, 0),
    ]


def test_corrupted_reply_then_resync() -> None:
    bad = bytearray(REPLY)
    bad[10] ^= 0x01
    data = b"\x00\x99" + READ + bytes(bad) + READ + REPLY
    parser = ModbusParser()
    events = parser.feed_events(data) + parser.flush()
    frames = [e.frame for e in events if isinstance(e, Located)]
    assert frames[0] == ReadRequest(0x50, 0x34, 12) and frames[1] == ReadRequest(0x50, 0x34, 12)
    assert frames[2] == ReadResponse(0x51, REPLY_VALUES)  # start unknown: pending read was for 0x50
    assert any(isinstance(e, ChecksumMismatch) and e.offset == 10 for e in events)
    assert sum(len(e.raw) for e in events if isinstance(e, Skipped)) == parser.counters.bytes_skipped
    assert 8 + 8 + len(REPLY) + parser.counters.bytes_skipped == len(data)


def test_flush_reports_truncated_reply_and_finds_frames_behind_a_false_start() -> None:
    parser = ModbusParser("bus")
    assert parser.feed(REPLY[:20]) == []
    assert parser.flush() == [Truncated(0, REPLY[:20])]
    # 0x50 0x03 0xF0 announces a 245-byte reply that never comes; the frames behind it must still be found
    parser = ModbusParser()
    assert parser.feed(b"\x50\x03\xf0" + READ + UNLOCK) == []
    events = parser.flush()
    assert [e.frame for e in events if isinstance(e, Located)] == [
        ReadRequest(0x50, 0x34, 12),
        WriteRequest(0x50, 0x69, 0xB588),
    ]
    assert events[0] == Skipped(0, b"\x50\x03\xf0")


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32))
def test_random_garbage_never_raises_and_accounts_every_byte(seed: int) -> None:
    rng = random.Random(seed)
    data = bytearray()
    for _ in range(20):
        data += bytes(rng.randrange(256) for _ in range(rng.randrange(0, 6)))
        data += rng.choice([READ, UNLOCK, REPLY, SAVE])
    parser = ModbusParser(rng.choice(["host", "bus", None]))
    events = []
    i = 0
    while i < len(data):
        n = rng.randrange(1, 40)
        events += parser.feed_events(bytes(data[i : i + n]))
        i += n
    events += parser.flush()
    used = sum(len(e.raw) for e in events if isinstance(e, Located | Skipped | Truncated))
    assert used == len(data)
    offsets = [e.offset for e in events]
    assert offsets == sorted(offsets)


def test_config_registers_decode_as_codes() -> None:
    values = decode_registers(0x00, (0, 0, 0x1E, 0x0B, 0x06, -12))
    assert values == {"save": 0, "calsw": 0, "rsw": 0x1E, "rrate": 0x0B, "baud": 0x06, "axoffset": -12}


def test_cross_check_with_umodbus() -> None:
    """An independent Modbus-RTU implementation (PyPI ``umodbus``) builds and parses the same frames."""
    umodbus = require_module("umodbus.client.serial.rtu")
    rng = random.Random(9)
    for _ in range(200):
        address, start, count = rng.randrange(1, 248), rng.randrange(0, 0x80), rng.randrange(1, 17)
        ours = ReadRequest(address, start, count).encode()
        assert ours == umodbus.read_holding_registers(address, start, count)
        values = tuple(rng.randrange(-32768, 32768) for _ in range(count))
        response = ReadResponse(address, values).encode()
        parsed = umodbus.parse_response_adu(response, ours)
        assert parsed == [v & 0xFFFF for v in values]
        register, value = rng.randrange(0, 0x90), rng.randrange(0, 0x10000)
        write = WriteRequest(address, register, value).encode()
        assert write == umodbus.write_single_register(address, register, value)
        assert umodbus.parse_response_adu(write, write) == value  # the echo
    assert umodbus.parse_response_adu(REPLY, umodbus.read_holding_registers(0x51, 0x34, 12)) == [
        v & 0xFFFF for v in REPLY_VALUES
    ]


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32))
def test_sniffer_finds_every_intact_frame_of_a_damaged_poll_sequence(seed: int) -> None:
    rng = random.Random(seed)
    data = bytearray()
    intact: list[object] = []
    for k in range(12):
        request = ReadRequest(0x50 + k % 3, rng.choice([0x34, 0x3D, 0x40, 0x51]), rng.randrange(1, 13))
        values = tuple(rng.randrange(-32768, 32768) for _ in range(request.count))
        for frame in (request, ReadResponse(request.address, values, start=request.start)):
            wire = bytearray(frame.encode())
            if rng.random() < 0.1:
                wire[rng.randrange(len(wire))] ^= 1 << rng.randrange(8)
                intact.append(None)  # a damaged frame also loses its partner's pairing
            else:
                intact.append(frame)
            data += wire
    parser = ModbusParser()
    got = parser.feed(bytes(data)) + [e.frame for e in parser.flush() if isinstance(e, Located)]
    expected = [f for f in intact if f is not None]
    found = [(type(f).__name__, f.address, getattr(f, "values", None)) for f in got]
    # every intact frame is decoded (a response after a damaged request may lack its start register)
    for f in expected:
        key = (type(f).__name__, f.address, getattr(f, "values", None))  # type: ignore[union-attr]
        assert key in found


@pytest.mark.parametrize("direction", [None, "bus"])
@pytest.mark.parametrize("chunk", [1, 3, 64])
def test_flush_tail_after_a_checksum_error_stays_in_stream_order(direction: str | None, chunk: int) -> None:
    # fuzzer find: a read whose response would run past the end made the parser remember offset 0 as the start of
    # the truncated tail; a damaged write at 2 was reported after it, and flush then re-reported 0.. as Truncated
    data = bytes.fromhex("01 03 10 06 00 34 00 0C AA BB")
    parser = ModbusParser(direction)  # type: ignore[arg-type]
    events = []
    for k in range(0, len(data), chunk):
        events += parser.feed_events(data[k : k + chunk])
    events += parser.flush()
    offsets = [e.offset for e in events]
    assert offsets == sorted(offsets)
    assert isinstance(events[-1], Truncated) and events[-1].offset > 2
    assert [type(e) for e in events if isinstance(e, ChecksumMismatch)] == [ChecksumMismatch]
    # Skipped and Truncated tile the stream exactly, end to end, with no byte reported twice
    tiles = [e for e in events if isinstance(e, (Skipped, Truncated))]
    assert b"".join(e.raw for e in tiles) == data
    assert all(a.offset + len(a.raw) == b.offset for a, b in itertools.pairwise(tiles))
    counters = parser.counters
    assert counters.bytes_skipped + len(events[-1].raw) == len(data) and counters.truncated == 1
