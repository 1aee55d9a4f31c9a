"""Flight-board emulator: bad input costs nothing (garbage, bad set-points), and the NED/FRD edge conversions."""

from __future__ import annotations

import math
import random
from collections.abc import Awaitable, Callable
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from aet_rt.kinematics.so3 import rot_x, rot_y, rot_z
from aet_rt.runtime import VirtualClock, run_virtual
from aet_rt.sim import ned
from aet_rt.sim.flight_board.modes import BoardMode, Flavour
from aet_rt.sim.flight_board.params import BoardParamType, ParamError, ParamStore
from aet_rt.sim.flight_board.setpoints import IgnoredSetpointError, attitude_target, position_target
from protocols.mavlink import dialect
from tests.sim.flight_board_rig import BoardBench

D: Any = dialect


def bench_run(body: Callable[[BoardBench], Awaitable[None]]) -> None:
    async def main() -> None:
        async with BoardBench(VirtualClock.current()) as bench:
            await body(bench)

    run_virtual(main())


def test_garbage_between_frames_loses_no_command() -> None:
    async def body(b: BoardBench) -> None:
        rng = random.Random(3)
        for _ in range(20):
            b.gcs.link.write(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 80))))
            b.gcs.link.write(b"\xfd\x09\x00")  # a false start
        assert await b.gcs.arm() == D.MAV_RESULT_ACCEPTED
        frame = bytearray(b.gcs.codec.encode(D.MAVLink_command_long_message(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0)))
        frame[-1] ^= 0xFF  # bad CRC: must be ignored, the board stays armed
        b.gcs.link.write(bytes(frame))
        await b.clock.sleep(0.3)
        assert b.board.core.armed and b.board.codec.counters.checksum_errors >= 1
        assert await b.gcs.arm(False) == D.MAV_RESULT_ACCEPTED

    bench_run(body)


def test_bad_setpoints_are_counted_and_ignored() -> None:
    async def body(b: BoardBench) -> None:
        bad = [
            D.MAVLink_set_attitude_target_message(0, 1, 1, 7, [0.0, 0.0, 0.0, 0.0], 0, 0, 0, 0.5),  # no direction
            D.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, math.nan),
            D.MAVLink_set_attitude_target_message(0, 1, 1, 7 | 64 | 128, [1, 0, 0, 0], 0, 0, 0, 0.5),  # all ignored
            D.MAVLink_set_position_target_local_ned_message(0, 1, 1, D.MAV_FRAME_GLOBAL_INT, 0, *[0.0] * 11),
        ]
        for _ in range(10):
            for msg in bad:
                b.gcs.send(msg)
            await b.clock.sleep(0.1)
        assert b.board.counters.bad_setpoints == 40
        assert await b.gcs.command(D.MAV_CMD_DO_SET_MODE, 1, 6, 0) == D.MAV_RESULT_TEMPORARILY_REJECTED

    bench_run(body)


def test_setpoint_decoding_in_sim_frames() -> None:
    q = Rotation.from_euler("ZYX", [0.3, 0.1, -0.2]).as_quat()  # NED/FRD yaw, pitch, roll
    msg = D.MAVLink_set_attitude_target_message(0, 1, 1, 0, [q[3], q[0], q[1], q[2]], 0.1, 0.2, 0.3, 1.7)
    sp = attitude_target(msg)
    assert sp.thrust == 1.0  # clipped to 0..1
    assert sp.body_rates is not None and sp.body_rates.tolist() == pytest.approx([0.1, -0.2, -0.3])
    assert sp.attitude is not None and ned.euler_ned(sp.attitude) == pytest.approx((-0.2, 0.1, 0.3))
    pos = D.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 0b100111111000, 1, 2, -3, *[0.0] * 6, 0.4, 0)
    target = position_target(pos)
    assert target.position is not None and target.position.tolist() == [2.0, 1.0, 3.0]
    assert target.velocity is None and target.acceleration is None and target.yaw_rate is None
    assert target.yaw == pytest.approx(math.pi / 2 - 0.4)
    with pytest.raises(IgnoredSetpointError, match="ignores position"):
        position_target(D.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 0b111111111, *[0.0] * 11))


def test_ned_edge_conversions() -> None:
    R = rot_z(0.7) @ rot_y(0.2) @ rot_x(-0.1)
    assert ned.attitude_from_ned(ned.attitude_to_ned(R)) == pytest.approx(R)
    q = ned.quaternion_ned(R)
    assert q[0] >= 0 and ned.attitude_from_quaternion_ned(q) == pytest.approx(R)
    # Level, heading east in the sim (ENU yaw 0) is yaw +90° in NED; a nose-up pitch keeps its sign.
    roll, pitch, yaw = ned.euler_ned(rot_z(0.0) @ rot_y(-0.25))
    assert (roll, pitch, yaw) == pytest.approx((0.0, 0.25, math.pi / 2))
    v = np.array([1.0, 2.0, 3.0])
    assert ned.world_to_ned(v).tolist() == [2.0, 1.0, -3.0]
    assert ned.ned_to_world(ned.world_to_ned(v)) == pytest.approx(v)
    assert ned.body_to_frd(v).tolist() == [1.0, -2.0, -3.0]
    for yaw_enu in (-3.0, -1.0, 0.0, 0.5, 2.5):
        assert ned.yaw_world_to_ned(ned.yaw_ned_to_world(yaw_enu)) == pytest.approx(yaw_enu)
    with pytest.raises(ValueError, match="no direction"):
        ned.attitude_from_quaternion_ned(np.zeros(4))


def test_param_store_types_and_flavours() -> None:
    px4, ardu = ParamStore(), ParamStore(flavour=Flavour.ARDUPILOT)
    index = px4.index_of("SYS_AUTOSTART")
    assert index is not None
    assert px4.from_wire(px4.wire_value(index), BoardParamType.INT32) == 4001
    assert ardu.wire_value(index) == 4001.0  # ArduPilot casts
    with pytest.raises(ParamError, match="type"):
        px4.set("MPC_LAND_SPEED", 1.0, BoardParamType.INT32)
    with pytest.raises(ParamError, match="outside"):
        px4.set("MPC_LAND_SPEED", 0.1, BoardParamType.REAL32)
    with pytest.raises(ParamError, match="no such"):
        px4.set("NOPE", 0.0, BoardParamType.REAL32)
    assert px4["MPC_LAND_SPEED"] == 0.7


def test_commands_with_nan_or_infinite_params_are_denied_not_fatal() -> None:
    async def body(b: BoardBench) -> None:
        nan, inf = math.nan, math.inf
        for command in (D.MAV_CMD_SET_MESSAGE_INTERVAL, D.MAV_CMD_REQUEST_MESSAGE, D.MAV_CMD_GET_MESSAGE_INTERVAL):
            assert await b.gcs.command(command, nan, nan) == D.MAV_RESULT_DENIED
        assert await b.gcs.command(D.MAV_CMD_DO_SET_MODE, 1, inf, nan) == D.MAV_RESULT_DENIED
        assert await b.gcs.command(D.MAV_CMD_COMPONENT_ARM_DISARM, nan) == D.MAV_RESULT_DENIED
        assert await b.gcs.arm() == D.MAV_RESULT_ACCEPTED  # the board is still serving

    bench_run(body)


def _random_message(name: str, rng: random.Random) -> Any:
    cls = D.mavlink_map[getattr(D, f"MAVLINK_MSG_ID_{name}")]
    values: dict[str, Any] = {}
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))  # wire order, not field order
    for field, kind in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        length = lengths[field]
        if kind == "char":
            value: Any = bytes(rng.randrange(32, 127) for _ in range(rng.randrange(length + 1)))
        elif kind in ("float", "double"):
            pick = [math.nan, math.inf, -math.inf, 0.0, 1e30, rng.uniform(-1e4, 1e4), float(rng.randrange(-2, 600))]
            value = rng.choice(pick)
        else:
            bits = int("".join(c for c in kind if c.isdigit()))
            lo, hi = (0, 2**bits - 1) if kind.startswith("u") else (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1)
            value = rng.choice([lo, hi, 0, 1, rng.randint(lo, hi)])
        if field in ("target_system", "target_component"):
            value = rng.choice([0, 1])
        values[field] = [value] * length if length and kind != "char" else value
    return cls(**values)


def test_random_field_values_never_stop_the_board() -> None:
    names = ("COMMAND_LONG", "COMMAND_INT", "SET_MODE", "SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_LOCAL_NED",
             "PARAM_REQUEST_READ", "PARAM_SET", "MISSION_COUNT", "TIMESYNC")  # fmt: skip

    async def body(b: BoardBench) -> None:
        rng = random.Random(11)
        for _ in range(60):
            for name in names:
                b.gcs.send(_random_message(name, rng))
            await b.clock.sleep(0.02)
        b.board.core.disarm(b.clock.now(), True)
        b.board.core.set_mode(BoardMode.POSCTL, b.clock.now())
        assert await b.gcs.arm() == D.MAV_RESULT_ACCEPTED  # still serving
        assert b.board.counters.received >= 60 * len(names)

    bench_run(body)
