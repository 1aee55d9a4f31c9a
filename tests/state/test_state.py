"""Vehicle state: one writer per field, consistent frozen snapshots, staleness, read-only arrays."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from aet_rt.state import (
    NEVER,
    ArmShape,
    ControlMode,
    DeviceHealth,
    DeviceState,
    EndDiskAttitude,
    Fields,
    FieldValueError,
    FlightBoardStatus,
    MotorDisplacement,
    NotOwner,
    ServoFeedback,
    Stamped,
    StateStore,
    UavAttitude,
    UnknownField,
    WriterConflict,
)
from aet_rt.state.fields import SCALAR_FIELDS


def _servo(position: float) -> ServoFeedback:
    return ServoFeedback(position, 0.5, 0.1, 7.4, 35.0)


def test_every_field_starts_with_a_value_never_stamped_and_invalid() -> None:
    snap = StateStore().snapshot()
    assert len(snap.servos) == 6 and len(snap.end_disks) == 3
    for stamped in (*snap.servos, *snap.end_disks, snap.motor_displacement, snap.uav_attitude, snap.odometry):
        assert stamped.stamp == NEVER and not stamped.valid
        assert not stamped.is_fresh(now=0.0, max_age=1e9)
    assert snap.servos[0].value.stale and math.isnan(snap.servos[0].value.position_rad)
    assert snap.mode.value is ControlMode.IDLE
    assert dict(snap.health) == {}


def test_a_field_has_one_writer_checked_at_claim_and_at_write() -> None:
    store = StateStore()
    bus = store.claim("servo_bus", [Fields.servo(i) for i in range(6)] + [Fields.MOTOR_DISPLACEMENT])
    with pytest.raises(WriterConflict) as conflict:
        store.claim("shape_estimator", [Fields.ARM_SHAPE, Fields.MOTOR_DISPLACEMENT])
    assert (conflict.value.field, conflict.value.owner, conflict.value.claimant) == (
        "motor_displacement",
        "servo_bus",
        "shape_estimator",
    )
    assert store.owner(Fields.ARM_SHAPE) is None  # a refused claim claims nothing
    with pytest.raises(NotOwner) as not_owner:
        store.publish("imu_array", Fields.servo(2), _servo(1.0), stamp=1.0)
    assert not_owner.value.owner == "servo_bus"
    with pytest.raises(NotOwner):
        store.publish("anyone", Fields.ODOMETRY, store.get(Fields.ODOMETRY).value, stamp=1.0)
    bus.publish(Fields.servo(2), _servo(1.0), stamp=1.0)
    assert store.snapshot().servos[2].value.position_rad == 1.0
    assert store.claim("servo_bus", [Fields.servo(0)]).writer == "servo_bus"  # re-claiming one's own is fine


def test_unknown_fields_and_wrong_types_are_refused_naming_the_field() -> None:
    store = StateStore(n_servos=6)
    with pytest.raises(UnknownField) as unknown:
        store.claim("servo_bus", [Fields.servo(6)])
    assert str(unknown.value) == "servos[6]: no such state field"
    ekf = store.claim("ekf", [Fields.UAV_ATTITUDE])
    with pytest.raises(FieldValueError) as wrong:
        ekf.publish(Fields.UAV_ATTITUDE, _servo(0.0), stamp=1.0)  # type: ignore[arg-type]
    assert wrong.value.field == "uav_attitude"
    with pytest.raises(FieldValueError, match="stamp"):
        ekf.publish(Fields.UAV_ATTITUDE, UavAttitude.unknown(), stamp=math.nan)
    assert store.snapshot().version == 0


def test_snapshot_does_not_change_while_a_task_holds_it() -> None:
    store = StateStore()
    disks = store.claim("imu_array", [Fields.end_disk(i) for i in range(3)])
    disks.publish(Fields.end_disk(1), EndDiskAttitude(0.1, 0.2, 0.0, 0.0), stamp=1.0)
    held = store.snapshot()
    assert store.snapshot() is held  # nothing written: the same object, no rebuild
    disks.publish(Fields.end_disk(1), EndDiskAttitude(0.3, 0.4, 0.0, 0.0), stamp=2.0)
    fresh = store.snapshot()
    assert held.end_disks[1].value.pitch_rad == 0.1 and held.end_disks[1].stamp == 1.0
    assert fresh.end_disks[1].value.pitch_rad == 0.3 and fresh.version == held.version + 1
    with pytest.raises(AttributeError):
        held.end_disks = ()  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        held.end_disks[1].value.pitch_rad = 9.0  # type: ignore[misc]


def test_arrays_are_read_only_copies_of_what_the_writer_passed() -> None:
    store = StateStore()
    encoders = store.claim("servo_bus", [Fields.MOTOR_DISPLACEMENT])
    buffer = np.arange(6.0) * 1e-3
    encoders.publish(Fields.MOTOR_DISPLACEMENT, MotorDisplacement(buffer, np.zeros(6)), stamp=1.0)
    buffer[:] = -1.0  # the writer reuses its buffer for the next cycle
    d = store.snapshot().motor_displacement.value.d_m
    assert d.tolist() == pytest.approx([0.0, 1e-3, 2e-3, 3e-3, 4e-3, 5e-3])
    with pytest.raises(ValueError, match="read-only"):
        d[0] = 1.0
    with pytest.raises(FieldValueError, match="shape"):
        MotorDisplacement(np.zeros(5), np.zeros(6))
    with pytest.raises(FieldValueError, match="shape"):
        ArmShape(np.zeros((2, 3)), np.zeros((3, 2)))


def test_arm_shape_gives_bending_and_direction_angles() -> None:
    alpha, beta = np.array([0.5, 1.0, 1.5]), np.array([0.0, np.pi / 2, -2.0])
    w = np.column_stack([-alpha * np.cos(beta), alpha * np.sin(beta)])
    shape = ArmShape(w, np.zeros((3, 2)))
    assert shape.bending_angles == pytest.approx(alpha)
    assert shape.direction_angles == pytest.approx(beta)


def test_freshness_and_invalidation() -> None:
    store = StateStore()
    imu = store.claim("imu_array", [Fields.end_disk(0)])
    imu.publish(Fields.end_disk(0), EndDiskAttitude(0.1, 0.0, 0.0, 0.0), stamp=10.0)
    disk = store.snapshot().end_disks[0]
    assert disk.age(10.004) == pytest.approx(0.004)
    assert disk.is_fresh(10.004, max_age=0.005)
    assert not disk.is_fresh(10.006, max_age=0.005)
    imu.invalidate(Fields.end_disk(0))
    held = store.snapshot().end_disks[0]
    assert (held.value.pitch_rad, held.stamp, held.valid) == (0.1, 10.0, False)
    assert not held.is_fresh(10.0, max_age=1.0)


def test_device_health_records_appear_when_claimed_and_are_read_only() -> None:
    store = StateStore()
    link = store.claim("flight_link", [Fields.health("flight_board"), Fields.FLIGHT_BOARD])
    assert store.snapshot().health["flight_board"].value.state is DeviceState.ABSENT
    counters = {"heartbeats": 10, "checksum_errors": 1}
    link.publish(
        Fields.health("flight_board"),
        DeviceHealth(DeviceState.DEGRADED, counters, "bad CRC on msg 30", last_good=4.5),
        stamp=5.0,
    )
    counters["heartbeats"] = 0
    record = store.snapshot().health["flight_board"].value
    assert record.counters == {"heartbeats": 10, "checksum_errors": 1}
    assert record.since_good(5.0) == pytest.approx(0.5)
    with pytest.raises(TypeError):
        record.counters["heartbeats"] = 1  # type: ignore[index]
    with pytest.raises(TypeError):
        store.snapshot().health["x"] = Stamped(record)  # type: ignore[index]
    with pytest.raises(WriterConflict):
        store.claim("servo_bus", [Fields.health("flight_board")])
    link.publish(Fields.FLIGHT_BOARD, FlightBoardStatus(True, "GUIDED", last_heartbeat=4.2), stamp=4.2)
    assert store.snapshot().flight_board.value.heartbeat_age(5.0) == pytest.approx(0.8)


def test_quaternions_must_be_unit() -> None:
    with pytest.raises(FieldValueError, match="norm"):
        UavAttitude(np.array([1.0, 0.1, 0.0, 0.0]), np.zeros(3))
    attitude = UavAttitude(np.array([np.cos(0.1), 0.0, 0.0, np.sin(0.1)]), np.zeros(3))
    assert not attitude.quaternion.flags.writeable


def test_snapshot_get_by_key_matches_attributes() -> None:
    store = StateStore()
    bus = store.claim("servo_bus", [Fields.servo(4)])
    bus.publish(Fields.servo(4), _servo(2.0), stamp=3.0)
    snap = store.snapshot()
    assert snap.get(Fields.servo(4)) is snap.servos[4]
    assert snap.get(Fields.MODE) is snap.mode
    with pytest.raises(UnknownField):
        snap.get(Fields.health("nobody"))


def test_every_scalar_field_lands_in_its_own_snapshot_attribute() -> None:
    store = StateStore()
    keys = list(SCALAR_FIELDS)
    writer = store.claim("everything", keys)
    for i, key in enumerate(keys):
        writer.publish(key, key.initial, stamp=float(i))
    snap = store.snapshot()
    assert {key.attr: getattr(snap, key.attr).stamp for key in keys} == {k.attr: float(i) for i, k in enumerate(keys)}
    assert len({key.attr for key in keys}) == len(keys) == len(snap._fields) - 4


def test_stale_lists_the_fields_past_their_limits() -> None:
    store = StateStore()
    ekf = store.claim("ekf", [Fields.UAV_ATTITUDE])
    imus = store.claim("imu_array", [Fields.end_disk(i) for i in range(3)])
    ekf.publish(Fields.UAV_ATTITUDE, UavAttitude(np.array([1.0, 0, 0, 0]), np.zeros(3)), stamp=1.000)
    imus.publish(Fields.end_disk(0), EndDiskAttitude(0.0, 0.0, 0.0, 0.0), stamp=0.990)
    limits = {Fields.UAV_ATTITUDE: 0.002, Fields.end_disk(0): 0.005, Fields.end_disk(1): 1.0}
    assert store.snapshot().stale(1.001, limits) == ("end_disks[0]", "end_disks[1]")
    assert store.snapshot().stale(1.003, {Fields.UAV_ATTITUDE: 0.002}) == ("uav_attitude",)


def test_snapshot_health_mapping_is_reused_until_a_health_record_is_written() -> None:
    from aet_rt.state import DeviceHealth, DeviceState, Fields, ImuSample, StateStore

    store = StateStore()
    health = store.claim("bus", [Fields.health("bus"), Fields.health("bus/s1")])
    imu = store.claim("board", [Fields.UAV_IMU])
    imu.publish(Fields.UAV_IMU, ImuSample(np.zeros(3), np.zeros(3)), 1.0)
    first = store.snapshot()
    imu.publish(Fields.UAV_IMU, ImuSample(np.ones(3), np.zeros(3)), 2.0)
    second = store.snapshot()
    assert second is not first and second.uav_imu.stamp == 2.0
    assert second.health is first.health  # nothing in it changed: the same read-only view
    health.publish(Fields.health("bus/s1"), DeviceHealth(DeviceState.OK, {"cycles": 3}), 3.0)
    third = store.snapshot()
    assert third.health is not second.health
    assert third.health["bus/s1"].value.counters["cycles"] == 3 and third.health["bus/s1"].stamp == 3.0
    assert third.health["bus"] == second.health["bus"]
    store.claim("imu", [Fields.health("imu1")])  # a new health field appears in the next snapshot
    assert set(store.snapshot().health) == {"bus", "bus/s1", "imu1"}


def test_reader_follows_its_field_and_records_share_only_immutable_arrays() -> None:
    from aet_rt.state import ImuSample, TendonSetpoint, frozen_floats

    store = StateStore()
    read = store.reader(Fields.UAV_IMU)
    assert read() is store.get(Fields.UAV_IMU)
    board = store.claim("board", [Fields.UAV_IMU])
    board.publish(Fields.UAV_IMU, ImuSample([0.0, 0.0, 9.8], (1, 2, 3)), 1.5)
    assert read().stamp == 1.5 and read().value.gyro_rad_s.tolist() == [1.0, 2.0, 3.0]
    with pytest.raises(UnknownField):
        store.reader(Fields.servo(6))
    frozen = frozen_floats([1.0, 2.0, 3.0, 4.0, 5.0, 6.0], (6,))
    buffer = np.arange(6.0)
    record = TendonSetpoint(frozen, buffer)
    assert record.d_m is frozen  # immutable: nothing to protect it from
    assert record.rate_m_s is not buffer and not record.rate_m_s.flags.writeable
    with pytest.raises(ValueError):
        record.rate_m_s.setflags(write=True)  # the copy views immutable bytes
    assert ImuSample([None, 1, 2], np.zeros(3)).accel_m_s2.tolist()[1:] == [1.0, 2.0]  # numpy's rules otherwise
