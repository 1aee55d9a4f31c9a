"""FlightLink faults are data: signing policy, a corrupt stream, link closure and reconnects, TIMESYNC."""

from __future__ import annotations

import asyncio
import itertools
import random
from pathlib import Path

import pytest

from aet_rt.config.devices import FlightBoardConfig
from aet_rt.devices.flight_link import FlightLink
from aet_rt.devices.signing import SigningSetupError
from aet_rt.runtime.testing import VirtualClock, virtual_test
from aet_rt.state import DeviceState, Fields, StateStore
from aet_rt.transport import ByteStream, MemoryLink, OpenFailed
from protocols.mavlink import signing_timestamp
from tests.devices.fake_autopilot import UNIX_T0, FakeAutopilot, flight_rig, write_key

KEY = bytes(range(32))


def signed(directory: Path) -> dict[str, object]:
    return {"enabled": True, "key_file": write_key(directory, KEY)}


@virtual_test
async def test_signed_both_ways(clock: VirtualClock, tmp_path: Path) -> None:
    async with flight_rig(fake_key=KEY, signing=signed(tmp_path)) as rig:
        await clock.sleep(2.5)
        assert rig.store.get(Fields.FLIGHT_BOARD).valid
        ours = rig.fake.received_of("HEARTBEAT")  # the fake (pymavlink, keyed) only accepts valid signatures
        assert len(ours) >= 2
        raw = bytes(ours[-1].get_msgbuf())
        assert raw[2] & 0x01  # MAVLINK_IFLAG_SIGNED
        stamp = int.from_bytes(raw[-12:-6], "little")
        assert abs(stamp - signing_timestamp(UNIX_T0 + clock.now())) < 200_000  # from the injected clock (< 2 s)
        assert rig.link.codec.counters.unsigned_refused == 0


@virtual_test
async def test_unsigned_board_refused_when_signing_is_required(clock: VirtualClock, tmp_path: Path) -> None:
    async with flight_rig(signing=signed(tmp_path)) as rig:
        await clock.sleep(2.5)
        assert not rig.store.get(Fields.FLIGHT_BOARD).valid
        health = rig.store.get(Fields.health("flight_board")).value
        assert health.state is DeviceState.ABSENT
        assert health.counters["unsigned_refused"] >= 3


@virtual_test
async def test_wrong_key_counted_as_signature_failures(clock: VirtualClock, tmp_path: Path) -> None:
    async with flight_rig(fake_key=bytes(32), signing=signed(tmp_path)) as rig:
        await clock.sleep(2.5)
        assert not rig.store.get(Fields.FLIGHT_BOARD).valid
        assert rig.store.get(Fields.health("flight_board")).value.counters["signature_failures"] >= 3


def test_signing_without_a_clock_mapping_is_refused(tmp_path: Path) -> None:
    async def main() -> None:
        cfg = FlightBoardConfig(link="memory:x", baud=None, signing=signed(tmp_path))
        with pytest.raises(SigningSetupError, match="unix_time"):
            FlightLink(cfg, StateStore(), VirtualClock.current())

    from aet_rt.runtime import run_virtual

    run_virtual(main())


@virtual_test
async def test_corrupt_stream_is_counted_and_nothing_crashes(clock: VirtualClock) -> None:
    rates = {"HEARTBEAT": 1.0, "ATTITUDE_QUATERNION": 100.0, "SCALED_IMU": 200.0}
    async with flight_rig(rates=rates, message_intervals={"SCALED_IMU": 200.0}, baud=921_600) as rig:
        rig.wire.to_host.bit_error_rate = 2e-4
        rig.wire.to_host.rng = random.Random(7)
        rng = random.Random(3)
        for _ in range(20):
            rig.fake.endpoint.write(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 80))))
            rig.fake.endpoint.write(b"\xfd" + bytes(rng.randrange(256) for _ in range(30)))  # false starts
            await clock.sleep(0.1)
        health = rig.store.get(Fields.health("flight_board")).value
        assert health.counters["checksum_errors"] > 0
        assert health.counters["bytes_skipped"] > 0
        assert health.state is DeviceState.DEGRADED
        assert not rig.task.done()
        assert rig.store.get(Fields.UAV_ATTITUDE).age(clock.now()) < 0.05
        assert rig.store.get(Fields.UAV_IMU).age(clock.now()) < 0.05
        rig.wire.to_host.bit_error_rate = 0.0
        await clock.sleep(2.5)
        assert rig.store.get(Fields.health("flight_board")).value.state is DeviceState.OK


@virtual_test
async def test_non_unit_quaternion_is_a_counted_fault(clock: VirtualClock) -> None:
    async with flight_rig(rates={"HEARTBEAT": 1.0, "ATTITUDE_QUATERNION": 10.0}) as rig:
        rig.fake.telemetry.q_ned = (0.0, 0.0, 0.0, 0.0)
        await clock.sleep(0.5)
        assert not rig.store.get(Fields.UAV_ATTITUDE).valid
        assert rig.link.counters["bad_values"] >= 4
        assert not rig.task.done()


@virtual_test
async def test_link_closed_fails_then_reconnects(clock: VirtualClock) -> None:
    wires: list[MemoryLink] = []
    fakes: list[FakeAutopilot] = []

    async def connect() -> ByteStream:
        wire = await MemoryLink(f"fb{len(wires)}").open()
        wires.append(wire)
        fake = FakeAutopilot(wire.device)
        fake.start()
        fakes.append(fake)
        return wire.host

    store = StateStore()
    cfg = FlightBoardConfig(link="memory:fb", baud=None, message_intervals={}, outgoing={"HEARTBEAT": 1.0})
    link = FlightLink(cfg, store, clock, connect=connect, reconnect_backoff_s=(0.5, 2.0))
    task = asyncio.create_task(link.run())
    try:
        await clock.sleep(1.5)
        assert store.get(Fields.health("flight_board")).value.state is DeviceState.OK
        wires[0].host.abort()  # the port went away under us
        await clock.sleep(0.1)
        health = store.get(Fields.health("flight_board")).value
        assert health.state is DeviceState.FAILED and "link closed" in (health.last_error or "")
        assert not link.connected and not link.send_attitude_target([1.0, 0.0, 0.0, 0.0], None, 0.5)
        await clock.sleep(1.55)  # past the watchdog's 3.1 s evaluation: not a tie whose order is the loop's choice
        assert len(wires) == 2 and link.connected
        assert store.get(Fields.health("flight_board")).value.state is DeviceState.OK
        assert link.counters["reconnects"] == 1
    finally:
        task.cancel()
        await asyncio.gather(task, return_exceptions=True)
        for fake in fakes:
            await fake.stop()
        for wire in wires:
            await wire.close()


@virtual_test
async def test_open_failures_back_off_and_give_up_without_raising(clock: VirtualClock) -> None:
    attempts: list[float] = []

    async def connect() -> ByteStream:
        attempts.append(clock.now())
        raise OpenFailed("/dev/ttyACM0", "no such device")

    store = StateStore()
    cfg = FlightBoardConfig(link="memory:fb", baud=None)
    link = FlightLink(cfg, store, clock, connect=connect, reconnect_backoff_s=(0.1, 0.4), max_reconnects=4)
    await link.run()  # returns: no exception escapes
    gaps = [round(b - a, 9) for a, b in itertools.pairwise(attempts)]
    assert gaps == [0.1, 0.2, 0.4, 0.4]
    health = store.get(Fields.health("flight_board")).value
    assert health.state is DeviceState.ABSENT and health.last_error == "gave up reconnecting"


@virtual_test
async def test_timesync_offset_estimated_and_board_requests_answered(clock: VirtualClock) -> None:
    async with flight_rig(outgoing={"HEARTBEAT": 1.0, "TIMESYNC": 2.0}, baud=921_600) as rig:
        await clock.sleep(2.2)
        offset = rig.link.timesync.offset_s
        assert offset is not None and offset == pytest.approx(5.0, abs=1e-4)  # the fake's clock is 5 s ahead
        best = rig.link.timesync.best
        assert best is not None and 0 < best.rtt_ns < 1_000_000
        rig.fake.send_now("TIMESYNC")
        await clock.sleep(0.01)
        answers = [m for m in rig.fake.received_of("TIMESYNC") if m.tc1 != 0]
        assert answers and answers[-1].tc1 == pytest.approx(clock.now() * 1e9, abs=1e7)


def test_signing_key_file_hex_raw_and_bad(tmp_path: Path) -> None:
    from aet_rt.config.devices import SigningConfig as Section
    from aet_rt.devices.signing import LinkSigning

    base = tmp_path
    write_key(base, KEY, "hex.key")
    (base / "raw.key").write_bytes(KEY)
    (base / "raw.key").chmod(0o600)
    (base / "bad.key").write_text("not a key")
    (base / "bad.key").chmod(0o600)
    for name in ("hex.key", "raw.key"):
        loaded = LinkSigning.load(Section(enabled=True, key_file=str(base / name)), "fb", lambda: UNIX_T0)
        assert loaded is not None and loaded.policy.secret_key == KEY and loaded.policy.require_signed
        assert loaded.policy.timestamp() == signing_timestamp(UNIX_T0)
    with pytest.raises(SigningSetupError, match="64 hex digits"):
        LinkSigning.load(Section(enabled=True, key_file=str(base / "bad.key")), "fb", lambda: UNIX_T0)
    with pytest.raises(SigningSetupError, match=r"missing\.key"):
        LinkSigning.load(Section(enabled=True, key_file=str(base / "missing.key")), "fb", lambda: UNIX_T0)
    assert LinkSigning.load(Section(), "fb", lambda: UNIX_T0) is None


@virtual_test
async def test_a_link_that_dies_at_once_keeps_backing_off(clock: VirtualClock) -> None:
    attempts: list[float] = []

    async def connect() -> ByteStream:
        attempts.append(clock.now())
        wire = await MemoryLink(f"dead{len(attempts)}").open()
        await wire.close()  # opens, then closes before a single byte
        return wire.host

    link = FlightLink(FlightBoardConfig(link="memory:fb", baud=None), StateStore(), clock, connect=connect,
                      reconnect_backoff_s=(0.1, 0.4), max_reconnects=3)
    await link.run()
    gaps = [round(b - a, 9) for a, b in itertools.pairwise(attempts)]
    assert gaps == [0.1, 0.2, 0.4]
