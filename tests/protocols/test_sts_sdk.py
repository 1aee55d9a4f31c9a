"""Cross-check against Feetech's own SDK (``scservo_sdk`` from PyPI feetech-servo-sdk) through a fake port.

The SDK builds instruction packets, our HostParser must decode them; our status packets go into the SDK's
read side, which must decode the same values. The SDK keeps its byte order in a module global (SCS_END):
every test sets it through ``PacketHandler(0)`` (STS, little-endian) and restores it.
"""

from __future__ import annotations

import random
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from protocols.sts import (
    BusParser,
    HostParser,
    Instruction,
    InstructionPacket,
    ServoError,
    StatusPacket,
    decode_registers_raw,
    decode_sign_magnitude,
    encode_raw,
    encode_sign_magnitude,
    encode_status,
    ping,
    read,
    reg_write,
    register,
    sync_read,
    sync_write,
    write,
)
from tests.external import require_module

scs = require_module("scservo_sdk")
scs_def = require_module("scservo_sdk.scservo_def")


class FakePort:
    """The port interface the SDK uses (PROTOCOLS.md §1): writes are captured, reads come from ``rx``."""

    def __init__(self, rx: bytes = b"") -> None:
        self.is_using = False
        self.written = bytearray()
        self.rx = bytearray(rx)

    def clearPort(self) -> None:
        pass

    def writePort(self, packet: list[int]) -> int:
        self.written += bytes(packet)
        return len(packet)

    def readPort(self, length: int) -> bytes:
        out = bytes(self.rx[:length])
        del self.rx[:length]
        return out

    def setPacketTimeout(self, packet_length: int) -> None:
        pass

    def isPacketTimeout(self) -> bool:
        return not self.rx


@contextmanager
def sdk() -> Iterator[Any]:
    previous = scs_def.SCS_GETEND()
    try:
        yield scs.PacketHandler(0)
    finally:
        scs_def.SCS_SETEND(previous)


def _frames(port: FakePort) -> list[InstructionPacket]:
    parser = HostParser()
    packets = parser.feed(bytes(port.written))
    assert parser.counters.bytes_skipped == 0 and not parser.flush()
    return packets


def test_sdk_instruction_packets_decode_identically() -> None:
    rng = random.Random(3032)
    with sdk() as ph:
        for _ in range(300):
            servo_id = rng.randrange(0, 253)
            address = rng.randrange(0, 256)
            kind = rng.choice(["ping", "read", "write", "reg_write", "action", "sync_write", "sync_read"])
            port = FakePort()
            if kind == "ping":
                ph.ping(port, servo_id)
                expected = [InstructionPacket(servo_id, Instruction.PING, b"")]
                ours = ping(servo_id)
            elif kind == "read":
                length = rng.randrange(1, 129)
                ph.readTx(port, servo_id, address, length)
                expected = [InstructionPacket(servo_id, Instruction.READ, bytes((address, length)))]
                ours = read(servo_id, address, length)
            elif kind in ("write", "reg_write"):
                data = [rng.randrange(256) for _ in range(rng.randrange(1, 40))]
                sdk_call = ph.writeTxOnly if kind == "write" else ph.regWriteTxOnly
                sdk_call(port, servo_id, address, len(data), data)
                instruction = Instruction.WRITE if kind == "write" else Instruction.REG_WRITE
                expected = [InstructionPacket(servo_id, instruction, bytes([address, *data]))]
                ours = (write if kind == "write" else reg_write)(servo_id, address, bytes(data))
            elif kind == "action":
                ph.action(port, 0xFE)
                expected = [InstructionPacket(0xFE, Instruction.ACTION, b"")]
                ours = None
            elif kind == "sync_write":
                length = rng.randrange(1, 7)
                ids = rng.sample(range(253), rng.randrange(1, 12))
                group = scs.GroupSyncWrite(port, ph, address, length)
                data = {i: bytes(rng.randrange(256) for _ in range(length)) for i in ids}
                for i in ids:
                    assert group.addParam(i, list(data[i]))
                group.txPacket()
                params = bytes((address, length)) + b"".join(bytes((i,)) + data[i] for i in ids)
                expected = [InstructionPacket(0xFE, Instruction.SYNC_WRITE, params)]
                ours = sync_write(address, length, data)
            else:
                length = rng.randrange(1, 129)
                ids = rng.sample(range(253), rng.randrange(1, 20))
                group = scs.GroupSyncRead(port, ph, address, length)
                for i in ids:
                    assert group.addParam(i)
                group.txPacket()
                expected = [InstructionPacket(0xFE, Instruction.SYNC_READ, bytes((address, length, *ids)))]
                ours = sync_read(address, length, ids)
            assert _frames(port) == expected, kind
            if ours is not None:
                assert ours == bytes(port.written), kind


def test_sdk_reads_our_status_packets() -> None:
    rng = random.Random(521)
    names = ["present_position", "present_speed", "present_load", "goal_position", "present_current"]
    with sdk() as ph:
        for _ in range(200):
            servo_id = rng.randrange(0, 253)
            reg = register(rng.choice(names))
            raw = rng.randint(reg.raw_min, reg.raw_max)
            reply = encode_status(
                StatusPacket(servo_id, ServoError(rng.choice([0, 1, 0x20, 0x2F])), encode_raw(reg, raw))
            )
            noise = bytes(rng.randrange(0, 255) for _ in range(rng.randrange(0, 4)))
            port = FakePort(noise + reply)
            value, result, error = ph.read2ByteTxRx(port, servo_id, reg.address)
            assert result == scs_def.COMM_SUCCESS
            assert error == reply[4]
            word = value if reg.sign_bit is None else scs_def.SCS_TOHOST(value, reg.sign_bit)
            assert word == raw
            assert decode_sign_magnitude(value, reg.sign_bit) == raw if reg.sign_bit is not None else value == raw
            assert BusParser().feed(noise + reply)[0].data == encode_raw(reg, raw)


def test_sdk_group_sync_read_of_our_replies() -> None:
    rng = random.Random(777)
    with sdk() as ph:
        for _ in range(50):
            ids = rng.sample(range(1, 253), rng.randrange(1, 7))
            values = {
                i: {
                    "pos": rng.randint(-4095, 4095),
                    "speed": rng.randint(-3000, 3000),
                    "load": rng.randint(-1000, 1000),
                }
                for i in ids
            }
            replies = b""
            for i in ids:
                data = (
                    encode_raw(register("present_position"), values[i]["pos"])
                    + encode_raw(register("present_speed"), values[i]["speed"])
                    + encode_raw(register("present_load"), values[i]["load"])
                )
                replies += encode_status(StatusPacket(i, ServoError.NONE, data))
            port = FakePort(replies)
            group = scs.GroupSyncRead(port, ph, 56, 6)
            for i in ids:
                group.addParam(i)
            assert group.txRxPacket() == scs_def.COMM_SUCCESS
            assert _frames(port) == [InstructionPacket(0xFE, Instruction.SYNC_READ, bytes((56, 6, *ids)))]
            ours = {s.servo_id: decode_registers_raw(56, s.data) for s in BusParser().feed(replies)}
            for i in ids:
                assert (
                    scs_def.SCS_TOHOST(group.getData(i, 56, 2), 15) == values[i]["pos"] == ours[i]["present_position"]
                )
                assert scs_def.SCS_TOHOST(group.getData(i, 58, 2), 15) == values[i]["speed"] == ours[i]["present_speed"]
                assert scs_def.SCS_TOHOST(group.getData(i, 60, 2), 10) == values[i]["load"] == ours[i]["present_load"]


def test_sdk_sign_helpers_agree_with_ours() -> None:
    rng = random.Random(15)
    for _ in range(2000):
        bit = rng.choice([10, 11, 15])
        value = rng.randint(-(1 << bit) + 1, (1 << bit) - 1)
        assert scs_def.SCS_TOSCS(value, bit) == encode_sign_magnitude(value, bit)
        assert scs_def.SCS_TOHOST(encode_sign_magnitude(value, bit), bit) == value


def test_sdk_rejects_what_our_bus_parser_rejects() -> None:
    """Both refuse a checksum-valid status packet with ERR bit 7 set or from ID 254, and take the control."""
    with sdk() as ph:
        control = encode_status(StatusPacket(1, ServoError.NONE, b"\x00\x00"))
        assert ph.rxPacket(FakePort(control))[1] == scs_def.COMM_SUCCESS
        assert len(BusParser().feed(control)) == 1
        for frame in (bytes.fromhex("FF FF 01 04 80 00 00 7A"), bytes.fromhex("FF FF FE 04 00 00 00 FD")):
            assert sum(frame[2:]) & 0xFF == 0xFF
            assert ph.rxPacket(FakePort(frame))[1] != scs_def.COMM_SUCCESS
            assert BusParser().feed(frame) == []
