"""The STS3032's motor, as its firmware behaves: position/speed modes, acceleration and speed limits, load from
the tendon tension the physics gives, supply voltage and winding temperature, and the protection that sets the
ERR bits (overload with torque shut-off, overheat, voltage).

Units are the servo's own (steps, steps/s, 0.1 % load) so the emulator's memory table maps onto it directly.
STS3032: 4096 steps/rev, 4.5 kg·cm stall torque at 6 V (docs/protocols.md#sts-bus).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum, IntFlag

STEPS_PER_REV = 4096
STALL_TORQUE_NM = 4.5 * 0.0980665


class MotorMode(IntEnum):
    POSITION = 0
    SPEED = 1
    PWM = 2
    STEP = 3


class ServoFault(IntFlag):
    NONE = 0
    VOLTAGE = 0x01
    ANGLE = 0x02
    OVERHEAT = 0x04
    OVERCURRENT = 0x08
    OVERLOAD = 0x20


_OVERLOAD, _VOLTAGE, _OVERHEAT = int(ServoFault.OVERLOAD), int(ServoFault.VOLTAGE), int(ServoFault.OVERHEAT)
_SPEED, _POSITION = MotorMode.SPEED, MotorMode.POSITION  # an Enum member lookup costs more than the arithmetic


@dataclass(frozen=True, slots=True)
class MotorParams:
    max_speed_steps_s: float = 3400.0  # ≈ 0.83 rev/s unloaded at 6 V
    position_gain_per_s: float = 25.0  # position mode: speed demand per step of error
    stall_torque_nm: float = STALL_TORQUE_NM
    supply_v: float = 6.0
    supply_resistance_ohm: float = 0.15  # voltage sag under load
    current_at_stall_a: float = 2.0
    thermal_time_constant_s: float = 120.0
    ambient_c: float = 25.0
    temperature_rise_at_stall_c: float = 60.0


@dataclass(slots=True)
class MotorRegisters:
    """The RAM/EEPROM values the motor obeys (raw register units)."""

    mode: MotorMode = MotorMode.POSITION
    torque_enable: int = 1
    goal_position: int = 2048
    goal_speed: int = 0  # steps/s (signed); in position mode the speed cap (0 = max)
    acceleration: int = 0  # 100 steps/s² per LSB, 0 = max
    torque_limit: int = 1000  # 0.1 %
    max_temperature_c: int = 70
    min_voltage_dv: int = 40
    max_voltage_dv: int = 80
    overload_torque_pct: int = 80
    protection_time_10ms: int = 20
    unloading_mask: int = 0x2C  # ERR bits that shut torque off (overheat, overcurrent, overload)


@dataclass(slots=True)
class MotorState:
    position_steps: float = 2048.0
    speed_steps_s: float = 0.0
    load_permille: float = 0.0  # signed 0.1 % of stall
    voltage_v: float = 6.0
    temperature_c: float = 25.0
    current_a: float = 0.0
    faults: ServoFault = ServoFault.NONE
    moving: bool = False
    overload_timer_s: float = 0.0
    _heat: float = field(default=0.0, repr=False)


class ServoMotor:
    """Integrates one servo's shaft; the caller supplies the external torque on the reel (N·m)."""

    def __init__(self, params: MotorParams | None = None) -> None:
        self.params = params or MotorParams()
        self.regs = MotorRegisters()
        self.state = MotorState(voltage_v=self.params.supply_v, temperature_c=self.params.ambient_c)
        self._thermal_dt = self._thermal_tau = -1.0
        self._thermal_blend = 0.0

    @property
    def shaft_angle_rad(self) -> float:
        return (self.state.position_steps - 2048.0) * 2.0 * math.pi / STEPS_PER_REV

    def step(self, dt: float, external_torque_nm: float) -> None:
        """One fused pass (speed demand, drive, electrical, protection): six motors step at the arm rate.

        Inlined, with min/max written as the comparisons they make and the enum members held as module
        constants: builtin calls and Enum attribute lookups cost more than the arithmetic (results unchanged)."""
        p, r, s = self.params, self.regs, self.state
        bits = int(s.faults)  # int: IntFlag operators are Python-level and slow
        torque_on = r.torque_enable == 1 and not (bits & r.unloading_mask)
        max_speed = p.max_speed_steps_s
        demand = 0.0
        if torque_on:  # the speed demand of the mode
            mode = r.mode
            if mode == _SPEED:
                demand = float(r.goal_speed)
            elif mode == _POSITION:
                demand = (r.goal_position - s.position_steps) * p.position_gain_per_s
                cap = abs(r.goal_speed) if r.goal_speed else max_speed
                demand = demand if demand < cap else cap  # max(-cap, min(cap, demand))
                demand = demand if demand > -cap else -cap
        sag = s.voltage_v / p.supply_v
        limit = max_speed * (sag if sag < 1.0 else 1.0)
        demand = demand if demand < limit else limit
        demand = demand if demand > -limit else -limit
        accel = r.acceleration * 100.0 if r.acceleration > 0 else 1e6
        speed = s.speed_steps_s
        step_max, delta = accel * dt, demand - speed
        delta = delta if delta < step_max else step_max
        delta = delta if delta > -step_max else -step_max
        commanded = speed + delta
        # The drive must hold the reel against the tendon load; beyond its torque limit the load back-drives it.
        stall = p.stall_torque_nm
        torque_cap = stall * r.torque_limit / 1000.0 if torque_on else 0.0
        load = abs(external_torque_nm)
        back_drive = 0.0
        if load > torque_cap:
            back_drive = math.copysign((load - torque_cap) / stall * max_speed, external_torque_nm)
        speed = commanded + back_drive if torque_on else back_drive
        s.speed_steps_s = speed
        s.position_steps += speed * dt
        drive = torque_cap if torque_cap < load else load  # min(load, torque_cap)
        s.load_permille = load_permille = math.copysign(1000.0 * drive / stall, -external_torque_nm) if drive else 0.0
        s.moving = moving = speed > 1.0 or speed < -1.0
        # electrical: current from the drive torque, supply sag, first-order winding temperature
        current = p.current_at_stall_a * drive / stall + (0.05 if moving else 0.0)
        s.current_a = current
        s.voltage_v = voltage = p.supply_v - p.supply_resistance_ohm * current
        target = p.ambient_c + p.temperature_rise_at_stall_c * (current / p.current_at_stall_a) ** 2
        tau = p.thermal_time_constant_s
        if dt != self._thermal_dt or tau != self._thermal_tau:
            self._thermal_dt, self._thermal_tau, self._thermal_blend = dt, tau, 1.0 - math.exp(-dt / tau)
        s.temperature_c = temperature = s.temperature_c + (target - s.temperature_c) * self._thermal_blend
        # protection (plain int bits); the overload latches until torque is re-enabled
        faults = bits & _OVERLOAD
        if not (r.min_voltage_dv / 10.0 <= voltage <= r.max_voltage_dv / 10.0):
            faults |= _VOLTAGE
        if temperature > r.max_temperature_c:
            faults |= _OVERHEAT
        if abs(load_permille) >= 10.0 * r.overload_torque_pct:
            s.overload_timer_s += dt
            if s.overload_timer_s >= r.protection_time_10ms * 0.01:
                faults |= _OVERLOAD
        else:
            s.overload_timer_s = 0.0
        if faults != bits:
            s.faults = ServoFault(faults)

    def set_torque_enable(self, value: int) -> None:
        """Writing torque enable clears a latched overload (as the firmware does) and 128 re-zeroes at 2048."""
        if value == 128:
            self.state.position_steps = 2048.0
            self.regs.goal_position = 2048
            return
        self.regs.torque_enable = value
        if value == 1:
            self.state.faults &= ~ServoFault.OVERLOAD
            self.state.overload_timer_s = 0.0
