"""STS packets: PROTOCOLS.md §1 reference vectors, encoder argument checks, round trips."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocols.errors import DecodeError, EncodeError
from protocols.sts import (
    MAX_STATUS_DATA,
    BusParser,
    HostParser,
    Instruction,
    InstructionPacket,
    ServoError,
    StatusPacket,
    SyncWordWriter,
    action,
    backup,
    checksum,
    decode_instruction,
    decode_registers,
    decode_status,
    encode_instruction,
    encode_status,
    offset_cal,
    ping,
    read,
    recovery,
    reg_write,
    reset_turns,
    restart,
    sync_read,
    sync_write,
    write,
)

# Deterministic examples, no deadline: the suite runs on a loaded 2-core machine.
FIXED = settings(deadline=None, derandomize=True, database=None, max_examples=200)


def h(text: str) -> bytes:
    return bytes.fromhex(text)


# (encoded by our API, PROTOCOLS.md bytes)
REFERENCE = [
    (write(1, 42, (2048).to_bytes(2, "little")), "FF FF 01 05 03 2A 00 08 C4"),
    (write(1, 42, (0x8000 | 100).to_bytes(2, "little")), "FF FF 01 05 03 2A 64 80 E8"),
    (
        sync_write(42, 2, {i + 1: v.to_bytes(2, "little") for i, v in enumerate((2048, 1024, 3072, 0, 4095, 2000))}),
        "FF FF FE 16 83 2A 02 01 00 08 02 00 04 03 00 0C 04 00 00 05 FF 0F 06 D0 07 2A",
    ),
    (
        sync_write(42, 6, {i: bytes.fromhex("00 08 00 00 E8 03") for i in (1, 2, 3, 4)}),
        "FF FF FE 20 83 2A 06 01 00 08 00 00 E8 03 02 00 08 00 00 E8 03 03 00 08 00 00 E8 03 04 00 08 00 00 E8 03 58",
    ),
    (sync_read(56, 8, [1, 2]), "FF FF FE 06 82 38 08 01 02 36"),
    (ping(1), "FF FF 01 02 01 FB"),
    (read(1, 56, 2), "FF FF 01 04 02 38 02 BE"),
    (reset_turns(1), "FF FF 01 02 0A F2"),
    (offset_cal(1, 1024), "FF FF 01 04 0B 00 04 EB"),
]

# Replies to SYNC_READ @56 L8 ids 1,2 built by hand from the documented values: position 2048 / 2047,
# speed 0, load 0, 12.1 V / 11.9 V, 30 / 35 °C; checksums worked out by hand.
REPLY_1 = "FF FF 01 0A 00 00 08 00 00 00 00 79 1E 55"
REPLY_2 = "FF FF 02 0A 00 FF 07 00 00 00 00 77 23 53"


@pytest.mark.parametrize(("encoded", "expected"), REFERENCE)
def test_reference_vectors_encode(encoded: bytes, expected: str) -> None:
    assert encoded == h(expected)


def test_reference_vectors_decode() -> None:
    parser = HostParser()
    packets = parser.feed(b"".join(h(e) for _, e in REFERENCE))
    assert [p.instruction for p in packets] == [
        Instruction.WRITE,
        Instruction.WRITE,
        Instruction.SYNC_WRITE,
        Instruction.SYNC_WRITE,
        Instruction.SYNC_READ,
        Instruction.PING,
        Instruction.READ,
        Instruction.RESET_TURNS,
        Instruction.OFFSET_CAL,
    ]
    first, negative, sync2 = packets[0], packets[1], packets[2]
    assert (first.servo_id, first.params[0], decode_registers(42, first.params[1:])) == (
        1,
        42,
        pytest.approx({"goal_position": 2048 * 2 * 3.141592653589793 / 4096}),
    )
    assert decode_registers(42, negative.params[1:])["goal_position"] == pytest.approx(
        -100 * 2 * 3.141592653589793 / 4096
    )
    assert sync2.servo_id == 0xFE and sync2.params[:2] == b"\x2a\x02"
    steps = [int.from_bytes(sync2.params[3 + 3 * k : 5 + 3 * k], "little") for k in range(6)]
    assert steps == [2048, 1024, 3072, 0, 4095, 2000]
    assert packets[4].params == bytes((56, 8, 1, 2))
    assert packets[6].params == bytes((56, 2))
    assert int.from_bytes(packets[8].params, "little") == 1024
    assert parser.counters.frames == 9 and parser.counters.bytes_skipped == 0


def test_sync_read_reference_replies() -> None:
    replies = BusParser().feed(h(REPLY_1) + h(REPLY_2))
    assert [r.servo_id for r in replies] == [1, 2]
    values = [decode_registers(56, r.data) for r in replies]
    assert [v["present_position"] for v in values] == pytest.approx(
        [2048 * 2 * 3.141592653589793 / 4096, 2047 * 2 * 3.141592653589793 / 4096]
    )
    assert [v["present_voltage"] for v in values] == pytest.approx([12.1, 11.9])
    assert [v["present_temperature"] for v in values] == [30, 35]
    assert all(r.error is ServoError.NONE for r in replies)
    built = encode_status(StatusPacket(1, ServoError.NONE, h("00 08 00 00 00 00 79 1E")))
    assert built == h(REPLY_1)


def test_read_echo_is_a_valid_status_packet() -> None:
    """The documented trap: without echo stripping an echoed READ decodes as a status packet."""
    (status,) = BusParser().feed(read(1, 56, 2))
    assert status == StatusPacket(1, ServoError.ANGLE, bytes((0x38, 0x02)))


def test_checksum_definition() -> None:
    assert checksum(h("01 04 02 38 02")) == 0xBE
    assert checksum(b"") == 0xFF


def test_explicit_decoders() -> None:
    assert decode_instruction(ping(7)) == InstructionPacket(7, Instruction.PING, b"")
    assert decode_status(h(REPLY_2)).servo_id == 2
    for bad in (b"", h("FF FF 01 02 01 FA"), h("FF FE 01 02 01 FB"), h("FF FF 01 05 01 FB"), h("FF FF 01 02 07 F5")):
        with pytest.raises(DecodeError):
            decode_instruction(bad)
    with pytest.raises(DecodeError):
        decode_status(h("FF FF FE 02 00 FF"))
    with pytest.raises(DecodeError):
        decode_status(encode_instruction(InstructionPacket(1, Instruction.SYNC_READ, b"")))


@pytest.mark.parametrize(
    ("call", "argument"),
    [
        (lambda: ping(255), "servo_id"),
        (lambda: ping(-1), "servo_id"),
        (lambda: read(254, 56, 2), "servo_id"),
        (lambda: read(300, 56, 2), "servo_id"),
        (lambda: read(1, 256, 2), "address"),
        (lambda: read(1, 56, 0), "length"),
        (lambda: read(1, 56, MAX_STATUS_DATA + 1), "length"),
        (lambda: write(1, 42, b""), "data"),
        (lambda: write(1, 42, bytes(253)), "data"),
        (lambda: write(255, 42, b"\x00"), "servo_id"),
        (lambda: reg_write(True, 42, b"\x00"), "servo_id"),  # type: ignore[arg-type]
        (lambda: recovery(254), "servo_id"),
        (lambda: offset_cal(1, 4096), "position"),
        (lambda: sync_read(56, 8, []), "ids"),
        (lambda: sync_read(56, 8, [1, 1]), "ids"),
        (lambda: sync_read(56, 8, [254]), "ids"),
        (lambda: sync_read(56, 8, range(252)), "ids"),
        (lambda: sync_write(42, 2, {1: b"\x00"}), "data[1]"),
        (lambda: sync_write(42, 2, {254: b"\x00\x00"}), "data"),
        (lambda: sync_write(42, 2, {}), "data"),
        (lambda: sync_write(42, 2, {i: b"\x00\x00" for i in range(100)}), "data"),
        (lambda: encode_instruction(InstructionPacket(1, 0x07, b"")), "instruction"),  # type: ignore[arg-type]
        (lambda: encode_status(StatusPacket(254, ServoError.NONE, b"")), "servo_id"),
        (lambda: encode_status(StatusPacket(1, ServoError(0x80), b"")), "error"),
    ],
)
def test_encoders_refuse_bad_arguments(call: object, argument: str) -> None:
    with pytest.raises(EncodeError) as info:
        call()  # type: ignore[operator]
    assert info.value.argument == argument


def test_broadcast_where_allowed() -> None:
    assert ping(254)[2] == 0xFE
    assert action() == h("FF FF FE 02 05 FA")
    for encoder in (restart, backup, reset_turns):
        assert encoder(254)[2] == 0xFE
    assert write(254, 40, b"\x01")[2] == 0xFE
    assert recovery(3) == encode_instruction(InstructionPacket(3, Instruction.RECOVERY, b""))


ids = st.integers(0, 253)
ids_or_broadcast = st.integers(0, 254)
addresses = st.integers(0, 255)
payloads = st.binary(min_size=1, max_size=252)


@st.composite
def instruction_calls(draw: st.DrawFn) -> tuple[bytes, InstructionPacket]:
    """(encoded bytes, the packet a decoder must find), one case per instruction."""
    kind = draw(st.sampled_from(list(Instruction)))
    if kind is Instruction.READ:
        i, a, n = draw(ids), draw(addresses), draw(st.integers(1, MAX_STATUS_DATA))
        return read(i, a, n), InstructionPacket(i, kind, bytes((a, n)))
    if kind in (Instruction.WRITE, Instruction.REG_WRITE):
        i, a, d = draw(ids_or_broadcast), draw(addresses), draw(payloads)
        encoder = write if kind is Instruction.WRITE else reg_write
        return encoder(i, a, d), InstructionPacket(i, kind, bytes((a,)) + d)
    if kind is Instruction.SYNC_READ:
        a, n = draw(addresses), draw(st.integers(1, MAX_STATUS_DATA))
        servo_ids = draw(st.lists(ids, min_size=1, max_size=40, unique=True))
        return sync_read(a, n, servo_ids), InstructionPacket(0xFE, kind, bytes((a, n, *servo_ids)))
    if kind is Instruction.SYNC_WRITE:
        a, n = draw(addresses), draw(st.integers(1, 8))
        servo_ids = draw(st.lists(ids, min_size=1, max_size=251 // (n + 1) - 1, unique=True))
        data = {i: draw(st.binary(min_size=n, max_size=n)) for i in servo_ids}
        params = bytes((a, n)) + b"".join(bytes((i,)) + d for i, d in data.items())
        return sync_write(a, n, data), InstructionPacket(0xFE, kind, params)
    if kind is Instruction.OFFSET_CAL:
        i, p = draw(ids_or_broadcast), draw(st.integers(0, 4095))
        return offset_cal(i, p), InstructionPacket(i, kind, p.to_bytes(2, "little"))
    if kind is Instruction.RECOVERY:
        i = draw(ids)
        return recovery(i), InstructionPacket(i, kind, b"")
    i = draw(ids_or_broadcast)
    simple = {Instruction.PING: ping, Instruction.ACTION: action, Instruction.RESTART: restart}
    simple |= {Instruction.BACKUP: backup, Instruction.RESET_TURNS: reset_turns}
    return simple[kind](i), InstructionPacket(i, kind, b"")


@FIXED
@given(instruction_calls())
def test_every_instruction_round_trips(case: tuple[bytes, InstructionPacket]) -> None:
    encoded, packet = case
    assert encoded[:2] == b"\xff\xff" and encoded[3] == len(encoded) - 4
    assert sum(encoded[2:]) & 0xFF == 0xFF
    assert HostParser().feed(encoded) == [packet]
    assert decode_instruction(encoded) == packet
    assert encode_instruction(packet) == encoded


@FIXED
@given(st.integers(0, 253), st.integers(0, 0x7F), st.binary(max_size=MAX_STATUS_DATA))
def test_status_round_trips(servo_id: int, error: int, data: bytes) -> None:
    packet = StatusPacket(servo_id, ServoError(error), data)
    encoded = encode_status(packet)
    parser = BusParser()
    assert parser.feed(encoded) == [packet]
    assert decode_status(encoded) == packet
    assert parser.counters.frames == 1


@FIXED
@given(
    st.integers(0, 0xFF),
    st.lists(st.tuples(st.integers(0, 253), st.integers(0, 0xFFFF)), min_size=1, max_size=20, unique_by=lambda p: p[0]),
)
def test_sync_word_writer_builds_what_sync_write_builds(address: int, pairs: list[tuple[int, int]]) -> None:
    writer = SyncWordWriter(address, [i for i, _ in pairs])
    words = [w for _, w in pairs]
    assert writer.frame(words) == sync_write(address, 2, {i: w.to_bytes(2, "little") for i, w in pairs})
    assert writer.frame(words) == writer.frame(words)  # no state carried between frames


def test_sync_word_writer_checks_ids_once_and_words_every_time() -> None:
    with pytest.raises(EncodeError, match="duplicate"):
        SyncWordWriter(46, [1, 1])
    with pytest.raises(EncodeError, match="ids"):
        SyncWordWriter(46, [254])
    with pytest.raises(EncodeError, match="address"):
        SyncWordWriter(256, [1])
    writer = SyncWordWriter(46, [1, 2])
    with pytest.raises(EncodeError, match=r"0\.\.0xFFFF"):
        writer.frame([0x10000, 0])
    with pytest.raises(EncodeError, match=r"0\.\.0xFFFF"):
        writer.frame([-1, 0])
    with pytest.raises(EncodeError, match="1 words for 2"):
        writer.frame([0])  # one word per ID
    assert writer.frame([1, 2]) == sync_write(46, 2, {1: b"\x01\x00", 2: b"\x02\x00"})  # nothing left behind
