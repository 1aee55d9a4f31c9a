"""The emulated flight battery: its voltage sags with thrust, and its charge drains with the current drawn."""

from __future__ import annotations

import pytest

from aet_rt.sim.flight_board.battery import BatteryModel


def test_voltage_sags_under_thrust_and_recovers_at_rest() -> None:
    b = BatteryModel()
    b.step(0.0, armed=False, dt=0.01)
    rest = b.voltage_v
    b.step(1.0, armed=True, dt=0.01)
    hover = b.voltage_v
    b.step(1.6, armed=True, dt=0.01)
    climb = b.voltage_v
    assert rest > hover > climb
    assert b.current_a == pytest.approx(0.5 + 220.0 * 1.6**1.5 / b.open_circuit_v, rel=1e-4)
    assert 14.0 < hover < rest <= 4 * 4.2


def test_a_hover_drains_the_pack_at_its_current() -> None:
    b = BatteryModel(charge=0.5)
    for _ in range(60 * 100):  # one minute of hover
        b.step(1.0, armed=True, dt=0.01)
    drawn_mah = (0.5 - b.charge) * b.capacity_mah
    assert drawn_mah == pytest.approx(b.current_a * 1000.0 / 60.0, rel=0.02)
    assert b.remaining_pct == round(100 * b.charge)


def test_an_empty_pack_stays_empty_and_reads_low() -> None:
    b = BatteryModel(charge=0.001)
    for _ in range(1000):
        b.step(1.0, armed=True, dt=0.1)
    assert b.charge == 0.0 and b.remaining_pct == 0 and b.cell_mv < 3300
