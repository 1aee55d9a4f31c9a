"""Pty pairs for real: master ByteStream on one end, pyserial(-asyncio) on the /dev/pts path of the other."""

from __future__ import annotations

import asyncio
import errno
from pathlib import Path

import pytest
import serial

from aet_rt.transport import LinkClosed, LinkKind, OpenFailed, PtyPair, SerialLink, open_link
from aet_rt.transport.serial_link import set_ftdi_latency_timer, tune_low_latency

GUARD = 5.0  # hang guard only


async def _read_exactly(link, n: int) -> bytes:
    got = bytearray()
    while len(got) < n:
        got += await asyncio.wait_for(link.read(), GUARD)
    return bytes(got)


@pytest.mark.asyncio
async def test_serial_link_on_the_slave_path_talks_to_the_master_both_ways() -> None:
    async with PtyPair(1_000_000) as pair:
        assert pair.slave_path.startswith("/dev/pts/")
        client = pair.client()
        await client.open()
        assert client.info.kind is LinkKind.PTY and client.info.baud == 1_000_000
        request = bytes.fromhex("FFFF0104023802BE")
        client.write(request)
        await client.drain()
        assert await _read_exactly(pair.master, len(request)) == request
        reply = bytes(range(256)) * 40  # every byte value, more than one kernel read: no translation, no loss
        pair.master.write(reply)
        await pair.master.drain()
        assert await _read_exactly(client, len(reply)) == reply
        await client.close()


@pytest.mark.asyncio
async def test_client_write_larger_than_the_tty_buffer_is_queued_and_drain_waits_for_it() -> None:
    async with PtyPair(1_000_000) as pair:
        client = pair.client()
        await client.open()
        burst = bytes(range(256)) * 1024  # 256 KiB: far beyond the pty buffer, so part of it must wait
        client.write(burst)
        client.write(b"tail")  # queued behind the burst, in order
        drained = asyncio.get_running_loop().create_task(client.drain())
        assert await _read_exactly(pair.master, len(burst) + 4) == burst + b"tail"
        await asyncio.wait_for(drained, GUARD)
        assert client.counters.bytes_tx == len(burst) + 4
        await client.close()


@pytest.mark.asyncio
async def test_client_write_after_the_pty_is_gone_loses_the_link_with_the_reason() -> None:
    pair = await PtyPair(1_000_000).open()
    client = pair.client()
    await client.open()
    await pair.close()
    with pytest.raises(LinkClosed) as info:
        for _ in range(1000):  # the hang-up reaches us either as a read (EIO) or as a failed write
            client.write(b"x")
            await asyncio.sleep(0)
    assert "connection lost" in info.value.reason and "failed" in info.value.reason
    with pytest.raises(LinkClosed):
        await asyncio.wait_for(client.read(), GUARD)
    await client.close()


@pytest.mark.asyncio
async def test_open_link_pty_spec_reaches_the_emulator_and_can_reopen() -> None:
    async with PtyPair(115_200) as pair:
        for text in (b"first", b"second"):
            link = await open_link(f"pty:{pair.slave_path}@115200")
            pair.master.write(text)
            assert await _read_exactly(link, len(text)) == text
            await link.close()


@pytest.mark.asyncio
async def test_blocking_vendor_style_client_on_the_slave_path() -> None:
    """A vendor SDK opens the path with plain pyserial; the pty is raw, so binary bytes pass untouched."""
    async with PtyPair(1_000_000) as pair:
        port = serial.Serial(pair.slave_path, 1_000_000, timeout=GUARD)
        try:
            port.write(b"\x00\x0d\x0a\x11\x13\x7f")  # NUL, CR, LF, XON, XOFF, DEL
            assert await _read_exactly(pair.master, 6) == b"\x00\x0d\x0a\x11\x13\x7f"
            pair.master.write(b"\x0d\x0a\x03")
            await pair.master.drain()
            assert port.read(3) == b"\x0d\x0a\x03"
        finally:
            port.close()


@pytest.mark.asyncio
async def test_master_read_after_close_raises_and_registry_forgets_it() -> None:
    pair = await PtyPair().open()
    await pair.close()
    await pair.close()
    with pytest.raises(LinkClosed):
        await pair.master.read()


@pytest.mark.asyncio
async def test_missing_serial_port_raises_open_failed_with_errno(tmp_path: Path) -> None:
    path = str(tmp_path / "ttyUSB9")
    with pytest.raises(OpenFailed) as info:
        await SerialLink(path, 1_000_000).open()
    assert info.value.port == path
    assert info.value.errno == errno.ENOENT
    assert isinstance(info.value, OSError)


def _fake_usb_serial(sysfs: Path, tty: str, value: str) -> Path:
    knob = sysfs / "bus" / "usb-serial" / "devices" / tty / "latency_timer"
    knob.parent.mkdir(parents=True)
    knob.write_text(value)
    return knob


def test_ftdi_latency_timer_is_lowered_when_writable(tmp_path: Path) -> None:
    knob = _fake_usb_serial(tmp_path, "ttyUSB0", "16\n")
    assert set_ftdi_latency_timer("/dev/ttyUSB0", 1, tmp_path) == (1, "")
    assert knob.read_text().strip() == "1"


def test_ftdi_latency_timer_refused_is_reported_not_raised(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _fake_usb_serial(tmp_path, "ttyUSB1", "16\n")

    def refuse(self: Path, *args: object, **kwargs: object) -> int:
        raise PermissionError(errno.EACCES, "Permission denied", str(self))

    monkeypatch.setattr(Path, "write_text", refuse)  # permission bits do not stop root, so refuse explicitly
    value, note = set_ftdi_latency_timer("/dev/ttyUSB1", 1, tmp_path)
    assert value == 16
    assert "stays 16 ms" in note and "Permission denied" in note


def test_no_latency_timer_for_non_usb_ports(tmp_path: Path) -> None:
    assert set_ftdi_latency_timer("/dev/ttyAMA0", 1, tmp_path) == (None, "")


def test_low_latency_refusal_is_a_note(tmp_path: Path) -> None:
    class NoLowLatency:
        def set_low_latency_mode(self, on: bool) -> None:
            raise ValueError("Failed to update ASYNC_LOW_LATENCY flag to True: [Errno 25] Inappropriate ioctl")

    report = tune_low_latency(NoLowLatency(), "/dev/ttyUSB0", tmp_path)
    assert report.async_low_latency is False
    assert report.latency_timer_ms is None
    assert "Inappropriate ioctl" in report.notes[0]


@pytest.mark.asyncio
async def test_low_latency_request_on_a_real_pty_is_refused_gracefully() -> None:
    """TIOCSSERIAL is not supported on a pty: the request must come back as a note, not an exception."""
    async with PtyPair() as pair:
        port = serial.Serial(pair.slave_path, 115200, timeout=0)
        try:
            report = tune_low_latency(port, pair.slave_path)
        finally:
            port.close()
    assert report.async_low_latency is False
    assert report.notes and "ASYNC_LOW_LATENCY" in report.notes[0]
