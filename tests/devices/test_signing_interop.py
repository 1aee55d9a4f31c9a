"""Our signatures and pymavlink's interoperate, both ways, over real UDP sockets: mavutil connections with
``setup_signing`` on the other side, our codec behind a pinned UDP link that admits only signed senders."""

from __future__ import annotations

import asyncio
from collections.abc import Iterator
from pathlib import Path

import pytest

from aet_rt.config.devices import SigningConfig as Section
from aet_rt.devices.signing import LinkSigning
from aet_rt.transport import UdpLink
from aet_rt.transport.pinning import PeerRule
from protocols.mavlink import MavlinkCodec, build_message
from tests.devices.fake_autopilot import write_key
from tests.external import require_module

mavutil = require_module("pymavlink.mavutil")
KEY = bytes(range(32))
GUARD = 10.0


@pytest.fixture(autouse=True)
def mavlink2(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """mavutil speaks MAVLink 2 (and so checks signatures) only with MAVLINK20 set when the dialect loads."""
    previous = mavutil.current_dialect
    monkeypatch.setenv("MAVLINK20", "1")
    mavutil.set_dialect("common")
    yield
    monkeypatch.delenv("MAVLINK20")
    mavutil.set_dialect(previous)


def _ours(tmp_path: Path) -> MavlinkCodec:
    loaded = LinkSigning.load(Section(enabled=True, key_file=write_key(tmp_path, KEY)), "fb", _unix_now)
    assert loaded is not None
    return MavlinkCodec(1, 191, signing=loaded.policy)


def _unix_now() -> float:
    import time

    return time.time()  # the other side (mavutil) stamps with the wall clock too


def _heartbeat(conn: object) -> None:
    conn.mav.heartbeat_send(2, 3, 0, 0, 4)  # type: ignore[attr-defined]


async def _read_messages(link: UdpLink, codec: MavlinkCodec) -> list[object]:
    return list(codec.feed(await asyncio.wait_for(link.read(), GUARD)))


@pytest.mark.asyncio
async def test_pymavlink_signed_frames_pin_and_are_accepted_unsigned_and_wrong_key_ones_refused(
    tmp_path: Path,
) -> None:
    codec = _ours(tmp_path)
    server = UdpLink(local=("127.0.0.1", 0), pin=PeerRule(host="127.0.0.1"))
    await server.open()
    server.admit_with(codec.admits)
    port = server.local_address[1]
    unsigned = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    wrong = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    wrong.setup_signing(bytes(32), sign_outgoing=True, link_id=1)
    good = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    good.setup_signing(KEY, sign_outgoing=True, link_id=2)
    try:
        _heartbeat(unsigned)
        _heartbeat(wrong)
        _heartbeat(good)  # the only one that pins
        got = await _read_messages(server, codec)
        assert [m.get_type() for m in got] == ["HEARTBEAT"] and got[0].get_signed()  # type: ignore[attr-defined]
        assert got[0].get_link_id() == 2  # type: ignore[attr-defined]
        assert server.counters.rx_unadmitted == 2 and server.peer is not None
        _heartbeat(unsigned)  # now a second sender on the same address: foreign while the pinned one talks
        _heartbeat(good)
        assert len(await _read_messages(server, codec)) == 1
        assert server.counters.rx_foreign == 1
    finally:
        for conn in (unsigned, wrong, good):
            conn.close()
        await server.close()


@pytest.mark.asyncio
async def test_our_signed_frames_verify_in_pymavlink_and_fail_with_another_key(tmp_path: Path) -> None:
    codec = _ours(tmp_path)
    listeners = []
    for key in (KEY, bytes(32)):
        conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=2, source_component=1)
        conn.setup_signing(key, sign_outgoing=False, allow_unsigned_callback=lambda *_: False)
        listeners.append(conn)
    links = [UdpLink(remote=("127.0.0.1", int(c.port.getsockname()[1]))) for c in listeners]
    try:
        for link in links:
            await link.open()
            link.write(codec.encode(build_message("HEARTBEAT", type=18, autopilot=8, base_mode=0, custom_mode=0,
                                                  system_status=4, mavlink_version=3)))
            await link.drain()
        right, other = listeners
        msg = right.recv_match(type="HEARTBEAT", blocking=True, timeout=GUARD)
        assert msg is not None and msg.get_signed() and msg.get_srcComponent() == 191
        assert other.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5) is None  # refused by pymavlink
    finally:
        for link in links:
            await link.close()
        for conn in listeners:
            conn.close()
