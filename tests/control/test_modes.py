"""Mode machine and failsafe detection: each trigger, its reaction, the time it took, recovery, refusals."""

from __future__ import annotations

from aet_rt.control.failsafes import FailsafeMonitor, FailsafeThresholds, HealthInputs
from aet_rt.control.modes import ArmMode, Event, EventKind, ModeMachine, Refusal, Transition, VehicleMode

E = EventKind


def _flying() -> ModeMachine:
    m = ModeMachine()
    for kind in (E.DEVICES_READY, E.ARM, E.TAKEOFF, E.AIRBORNE, E.ARM_ACTIVE):
        assert isinstance(m.handle(Event(kind, "test", 0.0)), Transition)
    assert m.vehicle is VehicleMode.HOLD and m.arm is ArmMode.ACTIVE
    return m


def _healthy(t: float, **kw: object) -> HealthInputs:
    base = dict(time_s=t, servo_missing_in_window=(0,) * 6, servo_overload=(False,) * 6, imu_age_s=(0.01,) * 3,
                odometry_age_s=0.005, heartbeat_age_s=0.2, consecutive_overruns=0)
    base.update(kw)
    return HealthInputs(**base)  # type: ignore[arg-type]


def test_normal_flight_sequence_logs_every_transition() -> None:
    m = _flying()
    m.handle(Event(E.TRACK, "waypoints", 1.0))
    m.handle(Event(E.LAND, "operator", 2.0))
    m.handle(Event(E.LANDED, "on ground", 3.0))
    m.handle(Event(E.DISARM, "operator", 4.0))
    assert m.vehicle is VehicleMode.IDLE
    assert [t.vehicle_to for t in m.transitions][-4:] == [VehicleMode.TRACK, VehicleMode.LAND, VehicleMode.ARMED,
                                                          VehicleMode.IDLE]
    assert all(t.reason for t in m.transitions)


def test_invalid_command_is_refused_and_changes_nothing() -> None:
    m = ModeMachine()
    out = m.handle(Event(E.TAKEOFF, "operator", 0.0))
    assert isinstance(out, Refusal) and "not allowed in vehicle mode 'init'" in out.reason
    assert m.vehicle is VehicleMode.INIT and not m.transitions


def test_servo_fault_relaxes_arm_within_window_and_blocks_reactivation() -> None:
    m, mon = _flying(), FailsafeMonitor(FailsafeThresholds(recover_s=0.5))
    for k in range(10):
        t = k * 0.01
        for ev in mon.evaluate(_healthy(t, servo_missing_in_window=(0, 0, min(k, 9), 0, 0, 0))):
            m.handle(ev)
        if m.arm is ArmMode.RELAX:
            break
    assert m.arm is ArmMode.RELAX and t <= 0.05 + 1e-9  # 5 missing replies → first evaluation that sees them
    assert isinstance(m.handle(Event(E.ARM_ACTIVE, "operator", t)), Refusal)
    for k in range(1, 80):
        for ev in mon.evaluate(_healthy(t + k * 0.01)):
            m.handle(ev)
    assert isinstance(m.handle(Event(E.ARM_ACTIVE, "operator", 2.0)), Transition)


def test_overload_bit_relaxes_arm() -> None:
    m, mon = _flying(), FailsafeMonitor()
    for ev in mon.evaluate(_healthy(0.0, servo_overload=(False, True, False, False, False, False))):
        m.handle(ev)
    assert m.arm is ArmMode.RELAX and "overload" in m.transitions[-1].reason


def test_stale_imu_drops_attitude_hold_to_motor_only_shape_control() -> None:
    m, mon = _flying(), FailsafeMonitor()
    m.handle(Event(E.ARM_ATTITUDE_HOLD, "operator", 0.0))
    for ev in mon.evaluate(_healthy(0.5, imu_age_s=(0.01, 0.3, 0.01))):
        m.handle(ev)
    assert m.arm is ArmMode.ACTIVE and "IMU" in m.transitions[-1].reason


def test_odometry_loss_lands() -> None:
    m, mon = _flying(), FailsafeMonitor()
    m.handle(Event(E.TRACK, "operator", 0.0))
    for ev in mon.evaluate(_healthy(1.0, odometry_age_s=0.25)):
        m.handle(ev)
    assert m.vehicle is VehicleMode.LAND


def test_link_loss_and_recovery() -> None:
    m, mon = _flying(), FailsafeMonitor(FailsafeThresholds(recover_s=0.3))
    for ev in mon.evaluate(_healthy(1.0, heartbeat_age_s=2.0)):
        m.handle(ev)
    assert m.vehicle is VehicleMode.LINK_LOST
    for k in range(5):
        for ev in mon.evaluate(_healthy(1.1 + 0.1 * k)):
            m.handle(ev)
    assert m.vehicle is VehicleMode.HOLD


def test_repeated_overruns_stop_tracking_then_land() -> None:
    m, mon = _flying(), FailsafeMonitor(FailsafeThresholds(recover_s=0.1))
    m.handle(Event(E.TRACK, "operator", 0.0))
    for ev in mon.evaluate(_healthy(1.0, consecutive_overruns=12)):
        m.handle(ev)
    assert m.vehicle is VehicleMode.HOLD
    for ev in mon.evaluate(_healthy(1.2)) + mon.evaluate(_healthy(1.4)):
        m.handle(ev)
    for ev in mon.evaluate(_healthy(1.5, consecutive_overruns=10)):
        m.handle(ev)
    assert m.vehicle is VehicleMode.LAND


def test_a_landing_interrupted_by_the_link_goes_on_landing() -> None:
    m = _flying()
    m.handle(Event(E.LAND, "operator", 1.0))
    m.handle(Event(E.LINK_LOST, "failsafe", 2.0, "failsafe"))
    assert m.vehicle is VehicleMode.LINK_LOST
    m.handle(Event(E.LINK_RESTORED, "failsafe", 3.0, "failsafe"))
    assert m.vehicle is VehicleMode.LAND  # never the milder HOLD after a landing


def test_a_link_lost_on_the_ground_recovers_to_the_ground() -> None:
    m = ModeMachine()
    for kind in (E.DEVICES_READY, E.ARM):
        m.handle(Event(kind, "test", 0.0))
    m.handle(Event(E.LINK_LOST, "failsafe", 1.0, "failsafe"))
    m.handle(Event(E.LINK_RESTORED, "failsafe", 2.0, "failsafe"))
    assert m.vehicle is VehicleMode.ARMED


def test_forced_landing_cannot_be_taken_over_but_an_operator_landing_can() -> None:
    m = _flying()
    m.handle(Event(E.LAND, "operator", 1.0))
    assert m.allows(E.HOLD) is None
    assert isinstance(m.handle(Event(E.HOLD, "operator", 1.5)), Transition) and m.vehicle is VehicleMode.HOLD
    m.handle(Event(E.ODOMETRY_LOST, "no odometry", 2.0, "failsafe"))
    assert m.vehicle is VehicleMode.LAND
    reason = m.allows(E.HOLD)
    assert reason is not None and "no odometry" in reason
    out = m.handle(Event(E.HOLD, "operator", 2.5))
    assert isinstance(out, Refusal) and m.vehicle is VehicleMode.LAND


def test_allows_changes_nothing_and_battery_low_refuses_takeoff() -> None:
    m = ModeMachine()
    assert m.allows(E.ARM) is not None and m.vehicle is VehicleMode.INIT and not m.refusals
    m.handle(Event(E.DEVICES_READY, "test", 0.0))
    m.handle(Event(E.ARM, "test", 0.0))
    m.handle(Event(E.BATTERY_LOW, "18 %", 0.5, "failsafe"))
    assert "battery low" in (m.allows(E.TAKEOFF) or "")
    assert isinstance(m.handle(Event(E.TAKEOFF, "operator", 1.0)), Refusal) and m.vehicle is VehicleMode.ARMED


def test_every_fault_has_a_response_in_every_flying_mode() -> None:
    from aet_rt.control.modes import VEHICLE_TRANSITIONS
    faults = (E.ODOMETRY_LOST, E.SERVO_BUS_LOST, E.TASK_FAILED, E.CONTROL_LOST, E.BATTERY_CRITICAL, E.GEOFENCE,
              E.OVERRUNS, E.OPERATOR_LOST, E.LINK_LOST)
    for mode in (VehicleMode.TAKEOFF, VehicleMode.HOLD, VehicleMode.TRACK):
        for fault in faults:
            assert (mode, fault) in VEHICLE_TRANSITIONS, (mode, fault)


def test_attitude_unhealthy_must_persist_before_control_is_lost() -> None:
    mon = FailsafeMonitor(FailsafeThresholds(attitude_unhealthy_s=2.0))
    kinds = []
    for k in range(40):
        t = 0.1 * k
        kinds += [e.kind for e in mon.evaluate(_healthy(t, attitude_healthy=(t >= 0.5 and t < 1.5) or t >= 2.0))]
    assert E.CONTROL_LOST not in kinds  # 1 s of gated accelerometer during a manoeuvre is not a lost attitude
    mon = FailsafeMonitor(FailsafeThresholds(attitude_unhealthy_s=2.0))
    seen = [t for t in (0.1 * k for k in range(40))
            if E.CONTROL_LOST in [e.kind for e in mon.evaluate(_healthy(t, attitude_healthy=False))]]
    assert seen and abs(seen[0] - 2.0) < 0.11
