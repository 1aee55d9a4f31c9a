"""The WitMotion emulator's register mirror written plainly: each output in LSB, rounded, saturated to int16 and
stored as a 16-bit word (the units of the WitMotion protocol: ±16 g, ±2000 °/s, ±180°, quaternion /32768, 0.01 °C)."""

from __future__ import annotations

from typing import Any

from protocols.witmotion.registers import Register

ACC_LSB_G = 16.0 / 32768.0
GYRO_LSB_DPS = 2000.0 / 32768.0
ANGLE_LSB_DEG = 180.0 / 32768.0
QUATERNION_LSB = 1.0 / 32768.0
TEMPERATURE_LSB_C = 0.01


def word16(value: float) -> int:
    """``value`` rounded, saturated to int16, as the unsigned 16-bit word a register holds."""
    return max(-32768, min(32767, round(value))) & 0xFFFF


def wrap_deg(angle: float) -> float:
    return (angle + 180.0) % 360.0 - 180.0


def data_registers(sample: Any) -> dict[int, int]:
    """Register address → word for the data registers a sample (an ImuSample) fills."""
    out: dict[int, int] = {}
    for k in range(3):
        out[Register.AX + k] = word16(sample.acc_g[k] / ACC_LSB_G)
        out[Register.GX + k] = word16(sample.gyro_dps[k] / GYRO_LSB_DPS)
        out[Register.ROLL + k] = word16(wrap_deg(sample.angles_deg[k]) / ANGLE_LSB_DEG)
        out[Register.HX + k] = sample.mag_lsb[k] & 0xFFFF
    for k in range(4):  # +1 is not representable: the largest word is 32767/32768
        out[Register.Q0 + k] = word16(min(sample.quaternion_wxyz[k], 32767 / 32768) / QUATERNION_LSB)
    out[Register.TEMP] = word16(sample.temperature_c / TEMPERATURE_LSB_C)
    return out
