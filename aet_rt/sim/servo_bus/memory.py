"""The STS3032 memory table of one emulated servo: factory image, EEPROM/RAM split, Lock(55), persistence.

The layout is :data:`protocols.sts.table.REGISTERS` (data, not code). EEPROM (0–39 and the factory block 80+)
has a saved image: a write there always changes the live value, but it is kept over a restart only if Lock was 0
when it was written. :meth:`ServoMemory.save` / :meth:`ServoMemory.load` keep the saved image in a JSON file (one
per servo). Factory values are those of Feetech's memory table where it gives them; the rest are documented
guesses (marked) — read a real unit before trusting them.
"""

from __future__ import annotations

import json
from pathlib import Path

from protocols.sts.table import BY_NAME, REGISTERS, Area, ServoRegister, decode_raw, encode_sign_magnitude

MEMORY_SIZE = 256
EEPROM_END = 40
LOCK_ADDRESS = BY_NAME["lock"].address
MODEL_STS3032 = 521  # as reported by third-party tools (docs/protocols.md#sts-bus)

FACTORY: dict[str, int] = {
    "firmware_major": 3,
    "firmware_minor": 10,  # ≥ 3.10: OFFSET_CAL exists
    "endianness": 0,
    "servo_major": MODEL_STS3032 & 0xFF,
    "servo_minor": MODEL_STS3032 >> 8,
    "id": 1,
    "baud_rate": 0,
    "return_delay": 250,  # 500 µs as shipped
    "status_return_level": 1,
    "min_angle_limit": 0,
    "max_angle_limit": 4095,
    "max_temperature": 70,
    "max_voltage": 80,
    "min_voltage": 40,
    "max_torque": 1000,
    "phase": 0x14,  # guess: bit 2 (1 step/s speed unit, as shipped), bit 4 (multi-turn feedback)
    "unloading_condition": 0x2C,  # overheat, overcurrent, overload shut torque off
    "led_alarm_condition": 0x2F,
    "position_p": 32,
    "position_d": 32,
    "position_i": 0,
    "min_startup_torque": 16,
    "integral_limit": 0,
    "cw_dead_zone": 1,
    "ccw_dead_zone": 1,
    "protection_current": 500,
    "angle_resolution": 1,
    "offset": 0,
    "mode": 0,
    "protective_torque": 20,
    "protection_time": 20,  # guess: 200 ms, the motor model's default
    "overload_torque": 80,
    "speed_p": 10,
    "overcurrent_protection_time": 200,
    "speed_i": 10,
    "torque_enable": 0,
    "acceleration": 0,
    "goal_position": 0,
    "goal_time": 0,
    "goal_speed": 0,
    "torque_limit": 1000,
    "lock": 1,
    "moving_speed_threshold": 2,
    "dts": 32,
    "speed_unit_coefficient": 50,
    "min_speed_limit": 0,
    "max_speed_limit": 254,
    "acceleration_limit": 254,
    "acceleration_multiplier": 1,
}


def encode_register(reg: ServoRegister, value: int) -> bytes:
    """A signed register value → its bytes, saturating instead of refusing (the servo reports what it has)."""
    value = max(reg.raw_min, min(reg.raw_max, int(value)))
    word = encode_sign_magnitude(value, reg.sign_bit) if reg.sign_bit is not None else value
    return word.to_bytes(reg.size, "little")


# name → (address, end, size, sign bit, raw min, raw max): get/set run a few thousand times per simulated second
_LAYOUT: dict[str, tuple[int, int, int, int | None, int, int]] = {
    r.name: (r.address, r.end, r.size, r.sign_bit, r.raw_min, r.raw_max) for r in REGISTERS
}
# (address, length) → (writable registers touched, writable addresses, True if every byte is writable RAM)
_SPANS: dict[tuple[int, int], tuple[tuple[ServoRegister, ...], frozenset[int], bool]] = {}


def _span(address: int, length: int) -> tuple[tuple[ServoRegister, ...], frozenset[int], bool]:
    """The writable registers a write of ``length`` bytes at ``address`` touches, its writable addresses, and
    whether every byte of it lands in writable RAM (the 500 Hz goal-speed write: one slice, nothing to save)."""
    key = (address, length)
    found = _SPANS.get(key)
    if found is None:
        touched = [r for r in REGISTERS if r.address < address + length and r.end > address]
        writable = frozenset(a for r in touched if r.writable for a in range(r.address, r.end))
        plain = all(a < MEMORY_SIZE and a in writable and not is_eeprom(a) for a in range(address, address + length))
        found = _SPANS[key] = (tuple(r for r in touched if r.writable), writable, plain)
    return found


def plain_write(address: int, length: int) -> tuple[ServoRegister, ...] | None:
    """The registers a host write of ``length`` bytes at ``address`` touches if every byte of it lands in writable
    RAM (what :meth:`ServoMemory.write` then does is one slice assignment); None if it does not."""
    touched, _, plain = _span(address, length)
    return touched if plain else None


def factory_image() -> bytearray:
    image = bytearray(MEMORY_SIZE)
    for name, value in FACTORY.items():
        reg = BY_NAME[name]
        image[reg.address : reg.end] = encode_register(reg, value)
    return image


def is_eeprom(address: int) -> bool:
    return address < EEPROM_END or address >= 80


class ServoMemory:
    """Live memory + the saved EEPROM image (what survives a restart)."""

    def __init__(
        self, saved: bytearray | None = None, path: Path | None = None, ram_overrides: dict[str, int] | None = None
    ) -> None:
        self.path = path
        self.saved = saved if saved is not None else factory_image()
        self.ram_overrides = dict(ram_overrides or {})
        self.live = bytearray(MEMORY_SIZE)
        self.power_on()

    @classmethod
    def open(cls, path: Path | None, overrides: dict[str, int] | None = None) -> ServoMemory:
        """The saved image from ``path`` if that file exists, else factory values with ``overrides``; RAM
        overrides (power-on values) apply either way."""
        overrides = overrides or {}
        ram = {k: v for k, v in overrides.items() if BY_NAME[k].area is Area.RAM}
        if path is not None and path.exists():
            return cls(load_image(path), path, ram)
        image = factory_image()
        for name, value in overrides.items():
            reg = BY_NAME[name]
            if reg.area is Area.EEPROM:
                image[reg.address : reg.end] = encode_register(reg, value)
        return cls(image, path, ram)

    def power_on(self) -> None:
        """RAM back to its power-on values, EEPROM from the saved image; torque limit ← max torque."""
        ram = factory_image()
        self.live[:] = ram
        for address in range(MEMORY_SIZE):
            if is_eeprom(address):
                self.live[address] = self.saved[address]
        self.set("torque_limit", self.get("max_torque"))
        for name, value in self.ram_overrides.items():
            self.set(name, value)

    def get(self, name: str) -> int:
        address, end, _, bit, _, _ = _LAYOUT[name]
        word = int.from_bytes(self.live[address:end], "little")  # decode_raw on the layout (tests/oracles)
        if bit is not None and word >> bit & 1:
            return -(word & ~(1 << bit))
        return word

    def set(self, name: str, value: int) -> None:
        """Set a register's live value (the firmware's own updates: present values, status), saturating."""
        address, end, size, bit, lo, hi = _LAYOUT[name]
        value = max(lo, min(hi, int(value)))  # encode_register on the layout (tests/oracles)
        if bit is not None and value < 0:
            value = (1 << bit) | -value
        self.live[address:end] = value.to_bytes(size, "little")

    def read(self, address: int, length: int) -> bytes:
        return bytes(self.live[address : address + length]).ljust(length, b"\x00")

    def write(self, address: int, data: bytes) -> tuple[ServoRegister, ...]:
        """A host write: bytes land in live memory (RO registers excepted); EEPROM bytes are saved when unlocked.

        Returns the writable registers touched, for the firmware to act on."""
        touched, writable, plain = _span(address, len(data))
        if plain:
            self.live[address : address + len(data)] = data
            return touched
        unlocked = self.live[LOCK_ADDRESS] == 0
        persisted = False
        for k, byte in enumerate(data):
            a = address + k
            if a >= MEMORY_SIZE or a not in writable:
                continue
            self.live[a] = byte
            if unlocked and is_eeprom(a):
                self.saved[a] = byte
                persisted = True
        if persisted:
            self.save()
        return touched

    def persist_eeprom(self) -> None:
        """Copy the live EEPROM into the saved image (BACKUP, OFFSET_CAL) and write the file."""
        for a in range(MEMORY_SIZE):
            if is_eeprom(a):
                self.saved[a] = self.live[a]
        self.save()

    def recover_factory(self) -> None:
        """RECOVERY: factory EEPROM (ID back to 1), saved and live."""
        factory = factory_image()
        for a in range(MEMORY_SIZE):
            if is_eeprom(a):
                self.saved[a] = factory[a]
                self.live[a] = factory[a]
        self.save()

    def save(self) -> None:
        if self.path is not None:
            save_image(self.path, self.saved)


def save_image(path: Path, image: bytearray) -> None:
    """EEPROM image as JSON: register name → raw value (readable, diffable), plus the raw bytes."""
    regs = {r.name: decode_raw(r, bytes(image[r.address : r.end])) for r in REGISTERS if r.area is Area.EEPROM}
    doc = {"format": "aet-sts-eeprom/1", "registers": regs, "bytes": bytes(image).hex()}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1, sort_keys=True))
    tmp.replace(path)


def load_image(path: Path) -> bytearray:
    doc = json.loads(path.read_text())
    raw = bytes.fromhex(doc["bytes"])
    if doc.get("format") != "aet-sts-eeprom/1" or len(raw) != MEMORY_SIZE:
        raise ValueError(f"{path}: not an aet STS EEPROM image")
    return bytearray(raw)
