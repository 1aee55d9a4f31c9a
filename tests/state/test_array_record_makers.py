"""Record makers of the array records build the same frozen records as the classes, from members already valid."""

from __future__ import annotations

import dataclasses
import random
from types import SimpleNamespace

import numpy as np
import pytest

from aet_rt.devices.flight_telemetry import MG_TO_M_S2, MRAD_TO_RAD, imu_from_scaled
from aet_rt.state import (
    ArmSetpoint,
    ArmShape,
    AttitudeTarget,
    ImuSample,
    MotorDisplacement,
    Odometry,
    ReelTorqueSetpoint,
    ServoCommand,
    TendonSetpoint,
    TensionCorrection,
    UavAttitude,
    UavEstimate,
    UavSetpoint,
    frozen_floats,
)
from protocols.records import record_maker

_CLASSES = [ArmSetpoint, ArmShape, ImuSample, MotorDisplacement, Odometry, ReelTorqueSetpoint, ServoCommand,
            TendonSetpoint, TensionCorrection, UavEstimate, UavSetpoint]


def _members(cls: type, rng: random.Random) -> list[object]:
    out: list[object] = []
    for f in dataclasses.fields(cls):
        shape = cls._ARRAYS.get(f.name)  # type: ignore[attr-defined]
        if shape is not None:
            out.append(frozen_floats([rng.uniform(-5, 5) for _ in range(int(np.prod(shape)))], shape))
        else:
            out.append(type(f.default)(rng.randrange(2)))  # the scalar members: ints, bools, floats
    return out


@pytest.mark.parametrize("cls", _CLASSES, ids=lambda c: c.__name__)
def test_maker_equals_the_class_on_frozen_members(cls: type) -> None:
    make = record_maker(cls)
    rng = random.Random(cls.__name__)
    for _ in range(20):
        members = _members(cls, rng)
        want, got = cls(*members), make(*members)
        assert type(got) is cls and got == want
        for f in dataclasses.fields(cls):  # the class shares immutable arrays too: the very same objects
            assert getattr(got, f.name) is getattr(want, f.name)
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(got, dataclasses.fields(cls)[0].name, None)
    with pytest.raises(TypeError):
        make(*members, None)


@pytest.mark.parametrize("cls", [UavAttitude, AttitudeTarget], ids=lambda c: c.__name__)
def test_maker_refuses_records_with_checks_of_their_own(cls: type) -> None:
    with pytest.raises(TypeError, match="__post_init__"):
        record_maker(cls)


def test_imu_from_scaled_equals_the_array_path() -> None:
    rng = random.Random(7)
    for _ in range(500):
        raw = {k: rng.randrange(-32768, 32768) for k in ("xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro")}
        sample = imu_from_scaled(SimpleNamespace(**raw))
        accel = np.array((raw["xacc"], raw["yacc"], raw["zacc"])) * MG_TO_M_S2 * (1, -1, -1)
        gyro = np.array((raw["xgyro"], raw["ygyro"], raw["zgyro"])) * MRAD_TO_RAD * (1, -1, -1)
        want = ImuSample(accel, gyro)
        assert sample.accel_m_s2.tobytes() == want.accel_m_s2.tobytes()
        assert sample.gyro_rad_s.tobytes() == want.gyro_rad_s.tobytes()
        assert not sample.accel_m_s2.flags.writeable and not sample.gyro_rad_s.flags.writeable
