"""One emulated WitMotion IMU on an end disk: register file, command semantics and the sensor model.

Sensor model: the World's true end-disk rotation, body rate and specific force, plus a per-unit constant bias
and white noise (seeded), quantised by the frame encoders. The angle output is the device's own fusion; it is
modelled as the truth turned by a small noise rotation, and the quaternion is taken from that same rotation, so
angle and quaternion frames agree as on a real unit. Angles are WitMotion's ZYX Euler (roll, pitch, yaw).

Commands (``FF AA REG DL DH`` or Modbus fn 06) need the unlock key within the last 10 s; RSW and RRATE act at
once, BAUD after SAVE; CALSW=1 (accelerometer calibration) stores the present accelerometer and gyro offsets,
which removes the bias when the disk is level and still; READADDR asks for a 0x5F reply.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from aet_rt.sim.world import EndDiskTruth
from protocols.witmotion.commands import OUTPUT_RATE_HZ, UNLOCK_KEY, BaudRate, Calibration, OutputRate
from protocols.witmotion.frames import STANDARD_GRAVITY, FrameType
from protocols.witmotion.registers import REGISTER_COUNT, Register

FloatArray = NDArray[np.float64]
UNLOCK_WINDOW_S = 10.0
FIRMWARE_VERSION = 0x46EB
_ACC_LSB_G = 16.0 / 32768.0
_GYRO_LSB_DPS = 2000.0 / 32768.0
_ANGLE_LSB_DEG = 180.0 / 32768.0
EARTH_FIELD_LSB = np.array([200.0, 0.0, -400.0])  # raw magnetometer counts in the world frame (chip-dependent)


@dataclass(frozen=True, slots=True)
class ImuNoise:
    """1-σ noise and bias magnitudes (bias drawn once per unit from N(0, σ))."""

    accel_noise_g: float = 0.002
    accel_bias_g: float = 0.01
    gyro_noise_dps: float = 0.05
    gyro_bias_dps: float = 0.2
    angle_noise_deg: float = 0.02

    @classmethod
    def none(cls) -> ImuNoise:
        return cls(0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class ImuSample:
    """One set of outputs in the IMU's units, before framing."""

    time_s: float
    acc_g: tuple[float, float, float]
    gyro_dps: tuple[float, float, float]
    angles_deg: tuple[float, float, float]  # roll, pitch, yaw
    quaternion_wxyz: tuple[float, float, float, float]
    mag_lsb: tuple[int, int, int]
    temperature_c: float
    height_m: float


@dataclass(slots=True)
class ImuFaults:
    unplugged: bool = False
    bit_error_rate: float = 0.0  # per bit of every byte the IMU sends
    stuck: bool = False  # outputs frozen at the last sample


def euler_zyx_deg(R: FloatArray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in degrees of R = Rz(yaw)·Ry(pitch)·Rx(roll)."""
    roll = math.atan2(R[2, 1], R[2, 2])
    pitch = math.asin(max(-1.0, min(1.0, -R[2, 0])))
    yaw = math.atan2(R[1, 0], R[0, 0])
    return (math.degrees(roll), math.degrees(pitch), math.degrees(yaw))


def _clip(v: float, limit: float) -> float:
    return max(-limit, min(limit, v))


def _default_registers() -> list[int]:
    regs = [0] * REGISTER_COUNT
    regs[Register.RSW] = 0x1E
    regs[Register.RRATE] = OutputRate.HZ_10
    regs[Register.BAUD] = BaudRate.B9600
    regs[Register.IICADDR] = 0x50
    regs[Register.VERSION] = FIRMWARE_VERSION
    return regs


class WitDevice:
    """Register file + sensor model of one IMU; ``sample`` reads the truth, ``command`` applies a write."""

    def __init__(self, rng: np.random.Generator, noise: ImuNoise | None = None) -> None:
        self.rng = rng
        self.noise = noise or ImuNoise()
        n = self.noise
        self.accel_bias_g = rng.normal(0.0, 1.0, 3) * n.accel_bias_g
        self.gyro_bias_dps = rng.normal(0.0, 1.0, 3) * n.gyro_bias_dps
        self.registers = _default_registers()
        self.saved = list(self.registers)
        self.unlocked_until = -math.inf
        self.faults = ImuFaults()
        self.read_requests: list[int] = []  # READADDR starts waiting for a 0x5F reply
        self.last: ImuSample | None = None
        self.yaw_offset_deg = 0.0
        self.on_save_baud: int | None = None

    # -- configuration -----------------------------------------------------------------------------------------
    def configure(self, rsw: int, rrate: int, baud_code: int, address: int) -> None:
        """Set and save the configuration (what the installer did once with the vendor tool)."""
        self.registers[Register.RSW] = rsw
        self.registers[Register.RRATE] = rrate
        self.registers[Register.BAUD] = baud_code
        self.registers[Register.IICADDR] = address
        self.saved = list(self.registers)
        self.on_save_baud = None

    @property
    def content_mask(self) -> int:
        return self.registers[Register.RSW]

    @property
    def rate_hz(self) -> float | None:
        """Output rate, None when off (RRATE OFF, SINGLE after its one set)."""
        code = self.registers[Register.RRATE]
        table = {int(v): hz for hz, v in OUTPUT_RATE_HZ.items()}
        return table.get(code)

    @property
    def baud(self) -> int:
        """The baud in effect (BAUD changes wait for SAVE)."""
        return BaudRate(self.saved[Register.BAUD]).bits_per_second

    @property
    def address(self) -> int:
        return self.registers[Register.IICADDR]

    def frame_types(self) -> list[FrameType]:
        mask = self.content_mask
        return [FrameType(0x50 + n) for n in range(11) if mask >> n & 1]

    # -- commands ----------------------------------------------------------------------------------------------
    def command(self, register: int, value: int, now: float) -> bool:
        """Apply one register write; False if refused (locked or out of range)."""
        if not 0 <= register < REGISTER_COUNT:
            return False
        if register == Register.KEY:
            if value == UNLOCK_KEY:
                self.unlocked_until = now + UNLOCK_WINDOW_S
            return True
        if now > self.unlocked_until:
            return False
        if register == Register.SAVE:
            self._save(value)
        elif register == Register.CALSW:
            self._calibrate(value)
        elif register == Register.READADDR:
            self.read_requests.append(value)
        elif register == Register.BAUD:
            if value not in BaudRate._value2member_map_:
                return False  # not a baud code: refused rather than leaving the UART at no rate
            self.registers[register] = value  # effective after SAVE
        else:
            self.registers[register] = value & 0xFFFF
        return True

    def _save(self, value: int) -> None:
        if value == 0x00:
            self.saved = list(self.registers)
        elif value == 0x01:  # factory defaults
            self.registers = _default_registers()
            self.saved = list(self.registers)
        elif value == 0xFF:  # restart: unsaved changes are lost
            self.registers = list(self.saved)
            self.unlocked_until = -math.inf

    def _calibrate(self, mode: int) -> None:
        self.registers[Register.CALSW] = mode
        if mode == Calibration.GYRO_ACC and self.last is not None:
            # The unit assumes it is level and still: what it reads now beyond (0, 0, 1 g) and 0 °/s is offset.
            acc = np.array(self.last.acc_g) - np.array([0.0, 0.0, 1.0]) + self._offsets("acc")
            gyro = np.array(self.last.gyro_dps) + self._offsets("gyro")
            for k, reg in enumerate((Register.AXOFFSET, Register.AYOFFSET, Register.AZOFFSET)):
                self.registers[reg] = round(acc[k] / _ACC_LSB_G) & 0xFFFF
            for k, reg in enumerate((Register.GXOFFSET, Register.GYOFFSET, Register.GZOFFSET)):
                self.registers[reg] = round(gyro[k] / _GYRO_LSB_DPS) & 0xFFFF
        elif mode == Calibration.ANGLE_Z_RESET and self.last is not None:
            self.yaw_offset_deg += self.last.angles_deg[2]
        if mode != Calibration.GYRO_ACC:
            self.registers[Register.CALSW] = Calibration.NORMAL

    def _offsets(self, kind: str) -> FloatArray:
        regs = (
            (Register.AXOFFSET, Register.AYOFFSET, Register.AZOFFSET)
            if kind == "acc"
            else (Register.GXOFFSET, Register.GYOFFSET, Register.GZOFFSET)
        )
        lsb = _ACC_LSB_G if kind == "acc" else _GYRO_LSB_DPS
        words = [self.registers[r] for r in regs]
        return np.array([(w - 0x10000 if w & 0x8000 else w) * lsb for w in words])

    # -- sensing -----------------------------------------------------------------------------------------------
    def sample(self, truth: EndDiskTruth, disk: int, now: float, height_m: float) -> ImuSample:
        """The outputs at ``now`` from the end disk ``disk`` (1-based) of the World's truth."""
        if self.faults.stuck and self.last is not None:
            return self.last
        n, rng = self.noise, self.rng
        i = disk - 1
        acc = truth.specific_force_m_s2[i] / STANDARD_GRAVITY + self.accel_bias_g - self._offsets("acc")
        acc = acc + rng.normal(0.0, 1.0, 3) * n.accel_noise_g
        gyro = np.degrees(truth.rate_rad_s[i]) + self.gyro_bias_dps - self._offsets("gyro")
        gyro = gyro + rng.normal(0.0, 1.0, 3) * n.gyro_noise_dps
        R = truth.rotation[i]
        if n.angle_noise_deg > 0.0:
            R = R @ Rotation.from_rotvec(np.radians(rng.normal(0.0, n.angle_noise_deg, 3))).as_matrix()
        if self.yaw_offset_deg:
            R = Rotation.from_euler("z", -self.yaw_offset_deg, degrees=True).as_matrix() @ R
        x, y, z, w = Rotation.from_matrix(R).as_quat()
        q = (w, x, y, z) if w >= 0.0 else (-w, -x, -y, -z)
        mag = R.T @ EARTH_FIELD_LSB
        sample = ImuSample(
            time_s=now,
            acc_g=tuple(_clip(float(v), 15.99) for v in acc),  # type: ignore[arg-type]
            gyro_dps=tuple(_clip(float(v), 1999.0) for v in gyro),  # type: ignore[arg-type]
            angles_deg=euler_zyx_deg(R),
            quaternion_wxyz=q,
            mag_lsb=(round(mag[0]), round(mag[1]), round(mag[2])),
            temperature_c=25.0,
            height_m=height_m,
        )
        self.last = sample
        self._store(sample)
        return sample

    def _store(self, s: ImuSample) -> None:
        """Mirror the outputs into the data registers (READADDR and Modbus reads return these)."""
        regs = self.registers

        def put(reg: int, value: float, lsb: float) -> None:
            regs[reg] = max(-32768, min(32767, round(value / lsb))) & 0xFFFF

        for k in range(3):
            put(Register.AX + k, s.acc_g[k], _ACC_LSB_G)
            put(Register.GX + k, s.gyro_dps[k], _GYRO_LSB_DPS)
            put(Register.ROLL + k, (s.angles_deg[k] + 180.0) % 360.0 - 180.0, _ANGLE_LSB_DEG)
            regs[Register.HX + k] = s.mag_lsb[k] & 0xFFFF
        for k in range(4):
            put(Register.Q0 + k, min(s.quaternion_wxyz[k], 32767 / 32768), 1.0 / 32768.0)
        put(Register.TEMP, s.temperature_c, 0.01)

    def register_block(self, start: int, count: int) -> list[int]:
        return [self.registers[start + k] for k in range(count)]

    def corrupt(self, data: bytes) -> bytes:
        """Bit errors on the way out (fault knob)."""
        p = self.faults.bit_error_rate
        if p <= 0.0 or not data:
            return data
        flips = self.rng.random(8 * len(data)) < p
        if not flips.any():
            return data
        out = bytearray(data)
        for bit in np.flatnonzero(flips):
            out[bit >> 3] ^= 1 << (bit & 7)
        return bytes(out)


@dataclass(slots=True)
class StreamCounters:
    periods: int = 0
    frames_sent: int = 0
    frames_dropped: int = 0  # did not fit the baud within the period
    commands: int = 0
    commands_refused: int = 0
    register_replies: int = 0
    modbus_replies: int = 0
    modbus_exceptions: int = 0
    extra: dict[str, int] = field(default_factory=dict)
