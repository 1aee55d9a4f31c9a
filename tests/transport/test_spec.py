"""Link specs: parsing, typed errors naming the bad part, lazy backends."""

from __future__ import annotations

import asyncio

import pytest

from aet_rt.transport import (
    BACKENDS,
    LinkKind,
    MemoryLink,
    OpenFailed,
    SerialLink,
    SpecError,
    UdpLink,
    make_link,
    open_link,
    parse_spec,
)
from tests.transport.vloop import run_virtual


@pytest.mark.parametrize(
    ("text", "fields"),
    [
        ("serial:/dev/ttyUSB0@1000000", {"scheme": "serial", "path": "/dev/ttyUSB0", "baud": 1_000_000}),
        ("serial:/dev/serial/by-id/usb-FTDI_FT232R-if00-port0@921600", {"baud": 921_600}),
        ("pty:/dev/pts/5@1000000", {"scheme": "pty", "path": "/dev/pts/5", "baud": 1_000_000}),
        ("pty:/dev/pts/5", {"path": "/dev/pts/5", "baud": None}),
        ("udp:127.0.0.1:14550", {"scheme": "udp", "host": "127.0.0.1", "port": 14550}),
        ("udpout:10.0.0.2:14555", {"scheme": "udpout", "host": "10.0.0.2", "port": 14555}),
        ("udp:[::1]:14550", {"host": "::1", "port": 14550}),
        ("tcp:localhost:5760", {"scheme": "tcp", "host": "localhost", "port": 5760}),
        ("memory:servo_bus", {"scheme": "memory", "path": "servo_bus", "baud": None}),
        ("memory:servo_bus@1000000", {"path": "servo_bus", "baud": 1_000_000}),
    ],
)
def test_good_specs_parse(text: str, fields: dict[str, object]) -> None:
    spec = parse_spec(text)
    for name, value in fields.items():
        assert getattr(spec, name) == value, name


def test_options_parse_as_booleans() -> None:
    spec = parse_spec("serial:/dev/ttyUSB0@1000000?half_duplex=1&low_latency=off")
    assert spec.option("half_duplex") is True
    assert spec.option("low_latency", True) is False
    assert parse_spec("udp:0.0.0.0:14550?follow_peer=yes").option("follow_peer")


@pytest.mark.parametrize(
    ("text", "part"),
    [
        ("ttyUSB0", "ttyUSB0"),
        ("can:vcan0", "can"),
        ("serial:/dev/ttyUSB0", "/dev/ttyUSB0"),
        ("serial:/dev/ttyUSB0@fast", "fast"),
        ("serial:/dev/ttyUSB0@0", "0"),
        ("serial:@1000000", "@1000000"),
        ("udp:127.0.0.1", "127.0.0.1"),
        ("udp:127.0.0.1:70000", "70000"),
        ("udp:127.0.0.1:port", "port"),
        ("udp::14550", ":14550"),
        ("udp:[::1:14550", "[::1:14550"),
        ("tcp:host:-1", "-1"),
        ("memory:", ""),
        ("serial:/dev/ttyUSB0@1000000?parity=E", "parity"),
        ("serial:/dev/ttyUSB0@1000000?half_duplex=maybe", "half_duplex=maybe"),
        ("udpout:1.2.3.4:5?follow_peer=1", "follow_peer"),
    ],
)
def test_bad_specs_name_the_bad_part(text: str, part: str) -> None:
    with pytest.raises(SpecError) as info:
        parse_spec(text)
    assert info.value.part == part
    assert info.value.spec == text
    assert isinstance(info.value, ValueError)


def test_backends_build_the_right_link_classes_without_opening() -> None:
    serial_link = make_link("serial:/dev/ttyUSB0@1000000?half_duplex=1")
    assert isinstance(serial_link, SerialLink)
    assert (serial_link.info.kind, serial_link.info.baud, serial_link.info.half_duplex) == (
        LinkKind.SERIAL,
        1_000_000,
        True,
    )
    assert not serial_link.is_open
    assert isinstance(make_link("udp:127.0.0.1:0"), UdpLink)
    assert set(BACKENDS) == {"serial", "pty", "udp", "udpout", "tcp", "memory"}


def test_memory_spec_opens_the_host_end_of_the_named_link() -> None:
    async def main() -> bytes:
        link = MemoryLink("spec_bus", 1_000_000)
        await link.device.open()
        host = await open_link("memory:spec_bus@1000000")
        assert host is link.host
        host.write(b"hi")
        got = await link.device.read()
        await link.close()
        return got

    assert run_virtual(main()) == b"hi"


def test_memory_spec_errors() -> None:
    keep = MemoryLink("spec_fast", 1_000_000)
    with pytest.raises(OpenFailed) as missing:
        make_link("memory:no_such_bus")
    assert "no_such_bus" in str(missing.value)
    with pytest.raises(SpecError) as baud:
        make_link("memory:spec_fast@500000")
    assert baud.value.part == "500000"
    assert keep.baud == 1_000_000


@pytest.mark.asyncio
async def test_open_link_on_a_missing_port_raises_open_failed_naming_it() -> None:
    with pytest.raises(OpenFailed) as info:
        await asyncio.wait_for(open_link("serial:/dev/does-not-exist@1000000"), 5.0)
    assert info.value.port == "/dev/does-not-exist"
