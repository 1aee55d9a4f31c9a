"""Every stream parser and dissector of :mod:`protocols`, with seed frames, for the fuzz driver; and the
one-input parsers of text from outside (``text_targets.py``: the YAML loader, operator commands, the HIL port).

Seeds are the valid frames the parsers themselves find in the capture files (``tools/captures``), plus
frames from the encoders where a capture lacks a direction (WitMotion commands, signed MAVLink).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import text_targets

CAPTURES = Path(__file__).resolve().parents[1] / "captures"
FUZZ_KEY = bytes(range(32))
FUZZ_STAMP = 300_000_000_000


@dataclass(frozen=True)
class Target:
    name: str
    make: Callable[[], Any]
    seeds: Callable[[], list[bytes]]
    records: bool = False  # a Dissector: feed returns JSON-ready dicts
    call: bool = False  # make() returns a function of one whole input (no stream state)


def _cls(module: str, name: str) -> Any:
    return getattr(importlib.import_module(module), name)


def _frames_in(capture: str, parser: Callable[[], Any]) -> list[bytes]:
    """The frames a parser finds in a capture (frame-aligned seeds)."""
    p = parser()
    data = (CAPTURES / capture).read_bytes()
    located = _cls("protocols.stream", "Located")
    frames = [e.raw for e in p.feed_events(data) + p.flush() if isinstance(e, located)]
    unique = list(dict.fromkeys(frames))
    return unique[:400]


def _wit_commands() -> list[bytes]:
    wit = importlib.import_module("protocols.witmotion")
    return [wit.encode_unlock(), wit.encode_save(), wit.encode_restart(), wit.encode_output_rate(200),
            wit.encode_baud(115200), wit.encode_device_address(0x51), wit.encode_command(0x27, 0x0034)]


def _signing() -> Any:
    policy = _cls("protocols.mavlink", "SigningPolicy")
    return policy(FUZZ_KEY, 0, lambda: FUZZ_STAMP, allow_unsigned=frozenset({"RADIO_STATUS"}))


def _mavlink_seeds(signed: bool) -> list[bytes]:
    frames = _frames_in("mavlink_flight.bin", lambda: _cls("protocols.mavlink", "MavlinkCodec")(0, 0))
    if not signed:
        return frames
    mav = importlib.import_module("protocols.mavlink")
    codec = mav.MavlinkCodec(1, 1, signing=_signing())
    decoder = mav.MavlinkCodec(0, 0)
    return [codec.encode(m) for m in decoder.feed(b"".join(frames[:200]))]


def _sts(name: str) -> Callable[[], Any]:
    return lambda: _cls("protocols.sts", name)()


def sts_frames() -> list[bytes]:
    return _frames_in("sts_bus.bin", _sts("RawParser"))


def wit_stream() -> list[bytes]:
    return _frames_in("wit_stream.bin", lambda: _cls("protocols.witmotion", "WitParser")())


def modbus() -> list[bytes]:
    return _frames_in("wit_modbus.bin", lambda: _cls("protocols.witmotion", "ModbusParser")(None))


def all_targets() -> list[Target]:
    wit = "protocols.witmotion"
    return [
        Target("sts.HostParser", _sts("HostParser"), sts_frames),
        Target("sts.BusParser", _sts("BusParser"), sts_frames),
        Target("sts.StsDissector(None)", lambda: _cls("protocols.sts", "StsDissector")(None), sts_frames, True),
        Target("sts.StsDissector(host)", lambda: _cls("protocols.sts", "StsDissector")("host"), sts_frames, True),
        Target("sts.StsDissector(bus)", lambda: _cls("protocols.sts", "StsDissector")("bus"), sts_frames, True),
        Target("witmotion.WitParser", lambda: _cls(wit, "WitParser")(), wit_stream),
        Target("witmotion.CommandParser", lambda: _cls(wit, "CommandParser")(), _wit_commands),
        Target("witmotion.ModbusParser(host)", lambda: _cls(wit, "ModbusParser")("host"), modbus),
        Target("witmotion.ModbusParser(bus)", lambda: _cls(wit, "ModbusParser")("bus"), modbus),
        Target("witmotion.ModbusParser(None)", lambda: _cls(wit, "ModbusParser")(None), modbus),
        Target("witmotion.WitStreamDissector(bus)", lambda: _cls(wit, "WitStreamDissector")(None), wit_stream, True),
        Target("witmotion.WitStreamDissector(host)", lambda: _cls(wit, "WitStreamDissector")("host"), _wit_commands,
               True),
        Target("witmotion.ModbusDissector", lambda: _cls(wit, "ModbusDissector")(None), modbus, True),
        Target("mavlink.MavlinkCodec", lambda: _cls("protocols.mavlink", "MavlinkCodec")(0, 0),
               lambda: _mavlink_seeds(False)),
        Target("mavlink.MavlinkCodec(signed)",
               lambda: _cls("protocols.mavlink", "MavlinkCodec")(0, 0, signing=_signing()),
               lambda: _mavlink_seeds(True)),
        Target("mavlink.MavlinkDissector", lambda: _cls("protocols.mavlink", "MavlinkDissector")(None),
               lambda: _mavlink_seeds(False), True),
        Target("config.yaml_loader", text_targets.yaml_loader, text_targets.yaml_seeds, call=True),
        Target("control.parse_command", text_targets.command_parser, text_targets.command_seeds, call=True),
        Target("hil.FaultController.handle_line", text_targets.fault_line_handler, text_targets.fault_seeds,
               call=True),
    ]
