from __future__ import annotations

from aet_rt.sim.servo_bus.motor import STALL_TORQUE_NM, MotorMode, ServoFault, ServoMotor


def _run(m: ServoMotor, seconds: float, torque: float = 0.0) -> None:
    for _ in range(int(seconds * 1000)):
        m.step(0.001, torque)


def test_position_mode_reaches_goal_with_speed_cap() -> None:
    m = ServoMotor()
    m.regs.goal_position, m.regs.goal_speed = 3048, 500
    _run(m, 0.5)
    assert 2048 + 0.5 * 500 * 0.95 < m.state.position_steps < 2048 + 0.5 * 500 + 1
    _run(m, 2.0)
    assert abs(m.state.position_steps - 3048) < 1.0 and not m.state.moving


def test_speed_mode_with_acceleration_limit() -> None:
    m = ServoMotor()
    m.regs.mode, m.regs.goal_speed, m.regs.acceleration = MotorMode.SPEED, 1000, 10  # 1000 steps/s²
    _run(m, 0.5)
    assert abs(m.state.speed_steps_s - 500.0) < 2.0
    _run(m, 1.0)
    assert abs(m.state.speed_steps_s - 1000.0) < 1e-6


def test_load_reports_tendon_torque_and_overload_shuts_torque_off() -> None:
    m = ServoMotor()
    _run(m, 0.1, -0.3 * STALL_TORQUE_NM)
    assert 290 < m.state.load_permille < 310
    _run(m, 0.5, -0.9 * STALL_TORQUE_NM)  # above the 80 % overload torque for more than 0.2 s
    assert m.state.faults & ServoFault.OVERLOAD
    start = m.state.position_steps
    _run(m, 0.2, -0.9 * STALL_TORQUE_NM)
    assert m.state.position_steps < start - 10  # torque off: the tendon back-drives the reel
    m.set_torque_enable(1)
    assert not m.state.faults & ServoFault.OVERLOAD


def test_voltage_fault_when_supply_out_of_range() -> None:
    m = ServoMotor()
    m.regs.min_voltage_dv = 65
    _run(m, 0.01)
    assert m.state.faults & ServoFault.VOLTAGE
