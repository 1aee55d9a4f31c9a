"""The scalar SpeedLoop and TensionLoop give bit for bit what their numpy element-wise forms give (the forms they
replaced, kept here as the oracles)."""

from __future__ import annotations

import numpy as np
import pytest

from aet_rt.control.arm_cascade import CascadeGains, SpeedLoop, TensionLoop


class _ArraySpeedLoop:
    """The array implementation the scalar one replaced: the oracle."""

    def __init__(self, gains: CascadeGains) -> None:
        self.gains = gains
        self._integral = np.zeros(6)
        self._last_command = np.zeros(6)
        self._stale_cycles = np.zeros(6, dtype=np.int64)

    def update(self, torque_sp_nm, torque_meas_nm, stale, dt):  # type: ignore[no-untyped-def]
        g = self.gains
        stale = np.asarray(stale, dtype=bool)
        self._stale_cycles = np.where(stale, self._stale_cycles + 1, 0)
        measured = np.asarray(torque_meas_nm)
        error = np.asarray(torque_sp_nm) - (measured if np.isfinite(measured).all() else np.nan_to_num(measured))
        candidate_integral = self._integral + error * dt
        unsat = g.torque_p_m_s_per_nm * error + g.torque_i_m_s2_per_nm * candidate_integral
        winding = (np.abs(unsat) > g.speed_limit_m_s) & (np.sign(unsat) == np.sign(error))
        self._integral = np.where(stale | winding, self._integral, candidate_integral)
        command = (g.torque_p_m_s_per_nm * error + g.torque_i_m_s2_per_nm * self._integral).clip(
            -g.speed_limit_m_s, g.speed_limit_m_s
        )
        hold = np.where(self._stale_cycles > g.stale_hold_cycles, 0.0, self._last_command)
        command = np.where(stale, hold, command)
        step = g.accel_limit_m_s2 * dt
        command = command.clip(self._last_command - step, self._last_command + step)
        self._last_command = command
        return command.copy()


def _inputs(rng: np.random.Generator, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    scale = 0.3 if k % 50 < 25 else 0.01  # long saturated stretches (anti-windup), then small errors
    setpoint = rng.normal(0.0, scale, 6)
    measured = rng.normal(0.0, scale, 6)
    if k % 97 == 0:
        measured[rng.integers(6)] = rng.choice([np.nan, np.inf, -np.inf])
    if k % 13 == 0:
        setpoint[rng.integers(6)] = 0.0
        measured[rng.integers(6)] = -0.0
    stale = rng.random(6) < (0.5 if 300 <= k < 400 else 0.05)  # a long stale stretch passes the hold time
    return setpoint, measured, stale


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_the_array_form_bit_for_bit(seed: int) -> None:
    gains = CascadeGains()
    scalar, oracle = SpeedLoop(gains), _ArraySpeedLoop(gains)
    rng = np.random.default_rng(seed)
    for k in range(2000):
        sp, meas, stale = _inputs(rng, k)
        dt = 0.002 if k % 7 else 0.0025
        got, want = scalar.update(sp, meas, stale, dt), oracle.update(sp, meas, stale, dt)
        assert got.tobytes() == want.tobytes(), k
        assert scalar.last_command.tobytes() == want.tobytes()
    scalar.reset()
    assert scalar.last_command.tobytes() == np.zeros(6).tobytes()


def test_takes_sequences_and_refuses_a_wrong_motor_count() -> None:
    loop = SpeedLoop(CascadeGains())
    out = loop.update([0.1] * 6, [0.0] * 6, [False] * 6, 0.002)
    assert out.shape == (6,) and np.all(out > 0.0)
    with pytest.raises(ValueError, match="6 values"):
        loop.update([0.1] * 5, [0.0] * 6, [False] * 6, 0.002)


class _ArrayTensionLoop:
    """The array implementation the scalar TensionLoop replaced: the oracle."""

    def __init__(self, gains: CascadeGains, holding_load) -> None:  # type: ignore[no-untyped-def]
        self.gains = gains
        self._holding_load = holding_load
        self._integral = np.zeros(6)

    def update(self, d_desired_m, d_measured_m, dt=0.0):  # type: ignore[no-untyped-def]
        g = self.gains
        error = np.asarray(d_desired_m) - np.asarray(d_measured_m)
        ff = self._holding_load(np.asarray(d_desired_m)) if self._holding_load else np.zeros(6)
        proportional = g.length_gain_nm_per_m * error + ff
        loaded = np.abs(ff) > g.tension_floor_nm
        floor = np.sign(ff) * g.tension_floor_nm

        def below_floor(raw):  # type: ignore[no-untyped-def]
            return loaded & (np.sign(raw) * np.sign(ff) * np.abs(raw) < g.tension_floor_nm)

        if dt > 0.0 and g.length_integral_per_s > 0.0:
            candidate = self._integral + g.length_gain_nm_per_m * g.length_integral_per_s * error * dt
            trial = proportional + candidate
            inside = (np.abs(trial) <= g.tension_limit_nm) & ~below_floor(trial) & (np.abs(error) < g.integral_zone_m)
            unwinding = np.sign(error) != np.sign(self._integral)
            self._integral = np.where(inside | unwinding, candidate, self._integral)
            self._integral = self._integral.clip(-g.tension_limit_nm, g.tension_limit_nm)
        raw = proportional + self._integral
        below = below_floor(raw)
        raw = np.where(below, floor, raw)
        torque = raw.clip(-g.tension_limit_nm, g.tension_limit_nm)
        return torque, np.abs(raw) > g.tension_limit_nm, below


def _holding(d: np.ndarray) -> np.ndarray:
    return 2.0 * d - 0.01 * np.sign(d)  # crosses the floor both ways, and is exactly zero at d = 0


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("with_load", [True, False])
def test_tension_matches_the_array_form_bit_for_bit(seed: int, with_load: bool) -> None:
    gains = CascadeGains()
    load = _holding if with_load else None
    scalar, oracle = TensionLoop(gains, load), _ArrayTensionLoop(gains, load)
    rng = np.random.default_rng(seed)
    for k in range(2000):
        scale = 0.05 if k % 40 < 10 else 0.002  # errors past the tension limit, then inside the integral zone
        desired = rng.normal(0.0, scale, 6)
        measured = desired + rng.normal(0.0, scale, 6)
        if k % 11 == 0:
            desired[rng.integers(6)] = 0.0
            measured[rng.integers(6)] = desired[0]
        dt = 0.0 if k % 17 == 0 else 0.005
        got = scalar.update(desired, measured, dt)
        torque, saturated, below = oracle.update(desired, measured, dt)
        assert got.torque_sp_nm.tobytes() == torque.tobytes(), k
        assert got.saturated.tolist() == saturated.tolist() and got.floor_active.tolist() == below.tolist()
        assert got.saturated.dtype == bool and got.floor_active.dtype == bool
