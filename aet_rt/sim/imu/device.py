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

from aet_rt.kinematics.mat3 import Mat3, Vec3, exp_rotation, mat_mul, rotation_z
from aet_rt.sim.end_disks import EndDiskTruth
from aet_rt.sim.imu.noise import NormalBlocks
from aet_rt.sim.ned import quaternion_xyzw
from protocols.records import record_maker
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
class ImuOutputs:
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


_Quat = tuple[float, float, float, float]
# plain ints, not IntEnum members: list indexing by an IntEnum goes through __index__ (these run per sample)
_AXO, _AYO, _AZO = tuple(int(r) for r in (Register.AXOFFSET, Register.AYOFFSET, Register.AZOFFSET))
_GXO, _GYO, _GZO = tuple(int(r) for r in (Register.GXOFFSET, Register.GYOFFSET, Register.GZOFFSET))
_RRATE, _BAUD, _RSW = int(Register.RRATE), int(Register.BAUD), int(Register.RSW)
_RATE_BY_CODE: dict[int, float] = {int(v): hz for hz, v in OUTPUT_RATE_HZ.items()}
_BPS_BY_CODE: dict[int, int] = {int(b): b.bits_per_second for b in BaudRate}
_EARTH_FIELD: tuple[float, float, float] = (200.0, 0.0, -400.0)


_DATA_REGISTERS = tuple(int(r) for r in (Register.AX, Register.GX, Register.ROLL, Register.HX, Register.Q0,
                                          Register.TEMP))  # fmt: skip
_FRAME_TYPES: dict[int, tuple[FrameType, ...]] = {}
# the registers _store fills from rounded values: AX..AZ, GX..GZ, ROLL..YAW, Q0..Q3, TEMP
_STORE_REGISTERS = (
    *(_DATA_REGISTERS[0] + k for k in range(3)), *(_DATA_REGISTERS[1] + k for k in range(3)),
    *(_DATA_REGISTERS[2] + k for k in range(3)), *(_DATA_REGISTERS[4] + k for k in range(4)), _DATA_REGISTERS[5],
)  # fmt: skip


def _euler_zyx_deg(R: Mat3) -> tuple[float, float, float]:
    """:func:`euler_zyx_deg` of a row-major 9-tuple."""
    roll = math.atan2(R[7], R[8])
    pitch = math.asin(max(-1.0, min(1.0, -R[6])))
    yaw = math.atan2(R[3], R[0])
    return (math.degrees(roll), math.degrees(pitch), math.degrees(yaw))


def _floats3(v: FloatArray) -> Vec3:
    x, y, z = v.tolist()
    return (x, y, z)


_new_sample = record_maker(ImuOutputs)  # from the model's floats, 3 × 200 samples a second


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
        self._normals = NormalBlocks(rng)  # the per-sample noise (the biases are drawn first, here)
        self.noise = noise or ImuNoise()
        n = self.noise
        # floats, not arrays: sample reads them 3 × 200 times a second (the same products as the arrays')
        self.accel_bias_g: Vec3 = _floats3(rng.normal(0.0, 1.0, 3) * n.accel_bias_g)
        self.gyro_bias_dps: Vec3 = _floats3(rng.normal(0.0, 1.0, 3) * n.gyro_bias_dps)
        self._registers = _default_registers()
        self._unstored: ImuOutputs | None = None  # the last sample while its data registers are not yet filled in
        self.saved = list(self._registers)
        self.unlocked_until = -math.inf
        self.faults = ImuFaults()
        self.read_requests: list[int] = []  # READADDR starts waiting for a 0x5F reply
        self.last: ImuOutputs | None = None
        self.yaw_offset_deg = 0.0
        self.on_save_baud: int | None = None

    @property
    def rng(self) -> np.random.Generator:
        """The unit's generator, where the per-sample draws so far have left it (sample's run ahead)."""
        self._normals.sync()
        return self._normals.rng

    @property
    def registers(self) -> list[int]:
        """The register file (a list, written in place). The last sample's outputs are mirrored into the data
        registers here, on the first access after it, not at every sample: 3 IMUs stream at 200 Hz and nothing
        reads them on the way (the stream's own reads, below, are of configuration registers only)."""
        if self._unstored is not None:
            sample, self._unstored = self._unstored, None
            self._store(sample)
        return self._registers

    @registers.setter
    def registers(self, value: list[int]) -> None:
        self._unstored = None  # a whole new file (factory reset, restart) replaces the pending outputs too
        self._registers = value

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
        return self._registers[_RSW]  # a configuration register: the pending outputs do not touch it

    @property
    def rate_hz(self) -> float | None:
        """Output rate, None when off (RRATE OFF, SINGLE after its one set)."""
        return _RATE_BY_CODE.get(self._registers[_RRATE])

    @property
    def baud(self) -> int:
        """The baud in effect (BAUD changes wait for SAVE)."""
        code = self.saved[_BAUD]
        bps = _BPS_BY_CODE.get(code)
        return bps if bps is not None else BaudRate(code).bits_per_second  # raises for a code off the table

    @property
    def address(self) -> int:
        return self.registers[Register.IICADDR]

    def frame_types(self) -> list[FrameType]:
        mask = self.content_mask
        kinds = _FRAME_TYPES.get(mask)
        if kinds is None:
            kinds = _FRAME_TYPES[mask] = tuple(FrameType(0x50 + n) for n in range(11) if mask >> n & 1)
        return list(kinds)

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
    def sample(self, truth: EndDiskTruth, disk: int, now: float, height_m: float) -> ImuOutputs:
        """The outputs at ``now`` from the end disk ``disk`` (1-based) of the World's truth."""
        if self.faults.stuck and self.last is not None:
            return self.last
        # Scalar arithmetic: numpy/scipy per-call overhead on 3-vectors dominates the arithmetic here.
        n = self.noise
        R, (tx, ty, tz), (fx, fy, fz), _ = truth.disks[disk - 1]
        regs = self._registers  # only the offset registers are read: the pending outputs do not touch them
        # the three noise vectors in one take: the same stream as three draws of 3 (a Generator fills in order)
        draw = self._normals.take(9 if n.angle_noise_deg > 0.0 else 6)
        # the offsets are register words as int16; min/max written as the comparisons they make (calls cost more)
        bx, by, bz = self.accel_bias_g
        wx, wy, wz = regs[_AXO], regs[_AYO], regs[_AZO]  # indexed, not a generator: it cost more than the reads
        k = n.accel_noise_g
        ax = fx / STANDARD_GRAVITY + bx - (wx - 0x10000 if wx & 0x8000 else wx) * _ACC_LSB_G + draw[0] * k
        ay = fy / STANDARD_GRAVITY + by - (wy - 0x10000 if wy & 0x8000 else wy) * _ACC_LSB_G + draw[1] * k
        az = fz / STANDARD_GRAVITY + bz - (wz - 0x10000 if wz & 0x8000 else wz) * _ACC_LSB_G + draw[2] * k
        bx, by, bz = self.gyro_bias_dps
        wx, wy, wz = regs[_GXO], regs[_GYO], regs[_GZO]
        k = n.gyro_noise_dps
        gx = math.degrees(tx) + bx - (wx - 0x10000 if wx & 0x8000 else wx) * _GYRO_LSB_DPS + draw[3] * k
        gy = math.degrees(ty) + by - (wy - 0x10000 if wy & 0x8000 else wy) * _GYRO_LSB_DPS + draw[4] * k
        gz = math.degrees(tz) + bz - (wz - 0x10000 if wz & 0x8000 else wz) * _GYRO_LSB_DPS + draw[5] * k
        if n.angle_noise_deg > 0.0:
            k = math.radians(n.angle_noise_deg)
            R = mat_mul(R, exp_rotation(k * draw[6], k * draw[7], k * draw[8]))
        if self.yaw_offset_deg:
            R = mat_mul(rotation_z(math.radians(-self.yaw_offset_deg)), R)
        qx, qy, qz, qw = quaternion_xyzw(R)
        q = (qw, qx, qy, qz) if qw >= 0.0 else (-qw, -qx, -qy, -qz)
        ex, ey, ez = _EARTH_FIELD
        mag = (R[0] * ex + R[3] * ey + R[6] * ez, R[1] * ex + R[4] * ey + R[7] * ez, R[2] * ex + R[5] * ey + R[8] * ez)
        ax, ay, az = (ax if ax < 15.99 else 15.99), (ay if ay < 15.99 else 15.99), (az if az < 15.99 else 15.99)
        ax, ay, az = (ax if ax > -15.99 else -15.99), (ay if ay > -15.99 else -15.99), (az if az > -15.99 else -15.99)
        gx, gy, gz = (gx if gx < 1999.0 else 1999.0), (gy if gy < 1999.0 else 1999.0), (gz if gz < 1999.0 else 1999.0)
        gx, gy = (gx if gx > -1999.0 else -1999.0), (gy if gy > -1999.0 else -1999.0)
        gz = gz if gz > -1999.0 else -1999.0
        mag_lsb = (round(mag[0]), round(mag[1]), round(mag[2]))
        sample = _new_sample(now, (ax, ay, az), (gx, gy, gz), _euler_zyx_deg(R), q, mag_lsb, 25.0, height_m)
        self.last = self._unstored = sample
        return sample

    def _store(self, s: ImuOutputs) -> None:
        """Mirror the outputs into the data registers (READADDR and Modbus reads return these): each value in LSB,
        rounded, saturated to int16, stored as a word, in one loop over the 14 words (the plain form it is checked
        against: tests/oracles/wit_registers.py)."""
        regs = self._registers
        a, g, q = s.acc_g, s.gyro_dps, s.quaternion_wxyz
        r, p, y = (((v + 180.0) % 360.0 - 180.0) / _ANGLE_LSB_DEG for v in s.angles_deg)
        top = 32767 / 32768
        values = (
            a[0] / _ACC_LSB_G, a[1] / _ACC_LSB_G, a[2] / _ACC_LSB_G,
            g[0] / _GYRO_LSB_DPS, g[1] / _GYRO_LSB_DPS, g[2] / _GYRO_LSB_DPS, r, p, y,
            (top if top < q[0] else q[0]) / (1.0 / 32768.0), (top if top < q[1] else q[1]) / (1.0 / 32768.0),
            (top if top < q[2] else q[2]) / (1.0 / 32768.0), (top if top < q[3] else q[3]) / (1.0 / 32768.0),
            s.temperature_c / 0.01,
        )  # fmt: skip
        for register, value in zip(_STORE_REGISTERS, values, strict=True):
            v = round(value)
            regs[register] = (-32768 if v < -32768 else 32767 if v > 32767 else v) & 0xFFFF
        hx = _DATA_REGISTERS[3]
        regs[hx], regs[hx + 1], regs[hx + 2] = (m & 0xFFFF for m in s.mag_lsb)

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
