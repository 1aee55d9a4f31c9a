"""Fuzz targets that take one whole input each (not a byte stream): the YAML config loader, the operator command
parser and the HIL fault port's line handler. Each call raises only on a bug: the typed refusal each of them
documents (ConfigError, OperatorCommandError, an ``ok: false`` reply) is the expected answer to bad input."""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
OneInput = Callable[[bytes], None]


def yaml_seeds() -> list[bytes]:
    """Each top-level section of the shipped configs as its own small document, and the hostile shapes."""
    import yaml

    seeds = []
    for name in ("sim.yaml", "hil.yaml", "vehicle_run.yaml", "vehicle.yaml"):
        tree = yaml.safe_load((CONFIGS / name).read_text(encoding="utf-8"))
        for key, value in tree.items():
            text = yaml.safe_dump({key: value}, sort_keys=False).encode()
            seeds += [text[:1500], text[:200]]
    seeds += [b"a: &a [*a]\n", b"l0: &l0 [x, x]\nl1: &l1 [*l0, *l0]\nl2: [*l1, *l1]\n", b"[[[[[[[[1]]]]]]]]\n",
              b"b: &b {c: 1}\nd:\n  <<: *b\n  e: !!timestamp 2001-12-14\n", b"f: !!binary aGVsbG8=\ng: !!set {a}\n"]
    return seeds


def yaml_loader() -> OneInput:
    from aet_rt.config import ConfigError, validate_tree
    from aet_rt.config.yamlsrc import SourceMap, parse_yaml_bytes

    def one(data: bytes) -> None:
        try:
            tree, lines = parse_yaml_bytes(data, "fuzz.yaml")
            if isinstance(tree, dict):
                tree.pop("extends", None)  # a file name: the loader's own tests cover where it may point
                validate_tree(tree, SourceMap(lines))
        except ConfigError:
            pass

    return one


def command_seeds() -> list[bytes]:
    lines: list[Any] = [
        {"cmd": "mode", "mode": "takeoff"}, {"cmd": "arm_mode", "mode": "attitude_hold"},
        {"cmd": "shape", "alpha_deg": [10, 20, 30], "beta_deg": [0, 90, 180]},
        {"cmd": "tip_pose", "position_m": [0.1, 0.0, -0.5], "tool_axis": [0, 0, -1]},
        {"cmd": "tip_pose", "position_m": [0.1, 0.0, -0.5], "quaternion_wxyz": [1, 0, 0, 0]},
        {"cmd": "disk_attitude", "disk": 2, "pitch_deg": 10.5, "roll_deg": -30},
        {"cmd": "waypoints", "points": [{"position_m": [0, 0, -2], "yaw_deg": 90, "duration_s": 3}]},
        {"cmd": "status"},
    ]
    return [json.dumps(x).encode() for x in lines] + [b"[" * 40 + b"]" * 40, b'{"cmd": "mode", "mode": 1e999}']


def command_parser() -> OneInput:
    from aet_rt.control.commands import OperatorCommandError, parse_command

    def one(data: bytes) -> None:
        with contextlib.suppress(OperatorCommandError):
            parse_command(data)

    return one


def fault_seeds() -> list[bytes]:
    lines: list[Any] = [
        {"fault": "servo_overload", "id": 3}, {"fault": "imu_unplug", "disk": 2},
        {"fault": "imu_stuck", "disk": 1}, {"fault": "link_loss", "device": "servo_bus", "seconds": 0.5},
        {"fault": "link_restore", "device": "imu1"}, {"fault": "bit_error_rate", "rate": 1e-4},
        {"fault": "drop_replies", "probability": 0.1}, {"fault": "late_replies", "probability": 0.2, "seconds": 0.01},
        {"fault": "latency", "device": "flight_board", "seconds": 0.02},
    ]
    return [json.dumps(x).encode() for x in lines] + [b"[" * 40 + b"]" * 40, b'{"fault": []}']


def fault_line_handler() -> OneInput:
    from aet_rt.hil.faults import Command, FaultController

    class ParseOnly(FaultController):
        """The port's parsing and replies; applying a valid command to a rig is the HIL tests' business."""

        def apply(self, cmd: Command) -> dict[str, Any]:
            return {}

    controller = ParseOnly(None)  # type: ignore[arg-type]

    def one(data: bytes) -> None:
        reply = controller.handle_line(data)
        if not isinstance(reply, dict) or not isinstance(reply.get("ok"), bool):
            raise AssertionError(f"reply is not an ok/error object: {reply!r}")
        json.dumps(reply)  # the reply must be writable back on the port

    return one
