"""The flight battery as the board measures it: a LiPo pack whose voltage sags with the current the motors draw.

State of charge is integrated from the current; the terminal voltage is the cells' open-circuit voltage at that
charge (a LiPo discharge curve) less the pack's internal resistance times the current. The current follows the
electrical power of the rotors, which grows with thrust to the power 3/2 (momentum theory), scaled so that a hover
draws ``hover_power_w``. What the board reports (SYS_STATUS, BATTERY_STATUS) is read from here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# LiPo open-circuit voltage per cell against state of charge (a typical 1C discharge curve)
_SOC = (0.0, 0.05, 0.1, 0.2, 0.5, 0.8, 0.9, 1.0)
_OCV_V = (3.30, 3.50, 3.60, 3.70, 3.80, 3.95, 4.05, 4.20)


@dataclass(slots=True)
class BatteryModel:
    cells: int = 4
    capacity_mah: float = 5000.0
    internal_resistance_ohm: float = 0.08  # the pack, wiring included
    hover_power_w: float = 220.0  # a 1.8 kg quadrotor
    avionics_current_a: float = 0.5
    charge: float = 0.95  # state of charge, 0..1: a fault knob (set it low to drain the battery)
    current_a: float = 0.0

    def step(self, thrust_over_hover: float, armed: bool, dt: float) -> None:
        """Advance ``dt`` seconds with the collective thrust at ``thrust_over_hover`` times the hover thrust."""
        power = self.hover_power_w * max(thrust_over_hover, 0.0) ** 1.5 if armed else 0.0
        self.current_a = self.avionics_current_a + power / max(self.open_circuit_v, 1.0)
        self.charge = max(0.0, self.charge - self.current_a * dt / (3.6 * self.capacity_mah))

    @property
    def open_circuit_v(self) -> float:
        return self.cells * float(np.interp(self.charge, _SOC, _OCV_V))

    @property
    def voltage_v(self) -> float:
        return max(0.0, self.open_circuit_v - self.internal_resistance_ohm * self.current_a)

    @property
    def cell_mv(self) -> int:
        return round(1000.0 * self.voltage_v / self.cells)

    @property
    def remaining_pct(self) -> int:
        return round(100.0 * self.charge)
