"""The board's scalar rate loop and mixer give what their numpy formulation gives, bit for bit."""

from __future__ import annotations

import numpy as np

from aet_rt.sim.flight_board.control import AttitudeController, FlightGains, Mixer, RateController, vee
from aet_rt.sim.quadrotor import QuadrotorParams

EDGES = (0.0, -0.0, 1e-300, -1e-300, 0.5, -0.5, 3.0, -3.0, 1e6, float("inf"), float("-inf"), float("nan"))


def _numpy_mix(inverse: np.ndarray, max_n: float, collective_n: float, torque: np.ndarray) -> np.ndarray:
    torque_only = inverse @ np.array([0.0, *torque]) / max_n
    base = collective_n / (4.0 * max_n)
    span = torque_only.max() - torque_only.min()
    if span > 1.0:
        torque_only = torque_only / span
    lo, hi = float(-torque_only.min()), float(1.0 - torque_only.max())
    base = lo if base < lo else base
    base = hi if base > hi else base
    out: np.ndarray = (base + torque_only).clip(0.0, 1.0)
    return out


class _NumpyRate:
    def __init__(self, g: FlightGains, p: QuadrotorParams) -> None:
        self.kp, self.ki, self.kd = (np.array(v) for v in (g.rate_p, g.rate_i, g.rate_d))
        self.limit, self.inertia = g.rate_integrator_limit_nm, np.array(p.inertia_kg_m2)
        self.integral, self.last = np.zeros(3), np.zeros(3)

    def update(self, rates: np.ndarray, sp: np.ndarray, dt: float, integrate: bool) -> np.ndarray:
        error = sp - rates
        if integrate and dt > 0.0:
            self.integral = (self.integral + self.inertia * self.ki * error * dt).clip(-self.limit, self.limit)
        derivative = (error - self.last) / dt if dt > 0.0 else np.zeros(3)
        self.last = error
        out: np.ndarray = self.inertia * (self.kp * error + self.kd * derivative) + self.integral
        return out


def _bits(a: object) -> bytes:
    return np.asarray(a, dtype=np.float64).tobytes()


def _torques(rng: np.random.Generator) -> list[tuple[float, np.ndarray]]:
    cases = [(float(c), rng.normal(scale=10 ** rng.uniform(-4, 1), size=3)) for c in rng.uniform(-5, 40, 3000)]
    cases += [(c, np.array([a, b, a])) for c in (0.0, 10.0, 30.0, float("nan")) for a in EDGES for b in EDGES]
    return cases


def test_mixer_matches_numpy() -> None:
    p = QuadrotorParams()
    mixer = Mixer(p)
    inverse = np.linalg.inv(p.allocation())
    with np.errstate(all="ignore"):
        for collective, torque in _torques(np.random.default_rng(5)):
            expected = _numpy_mix(inverse, p.max_thrust_per_motor_n, collective, torque)
            assert _bits(mixer.mix(collective, torque)) == _bits(expected), (collective, torque)
            assert _bits(mixer.mix(collective, tuple(torque.tolist()))) == _bits(expected)


def test_rate_controller_matches_numpy() -> None:
    g, p = FlightGains(), QuadrotorParams()
    ours, ref = RateController(g, p), _NumpyRate(g, p)
    rng = np.random.default_rng(9)
    for k in range(3000):
        rates, sp = rng.normal(scale=2.0, size=3), rng.normal(scale=2.0, size=3)
        if k % 97 == 0:
            rates[k % 3] = EDGES[k % len(EDGES)]
        dt = (0.002, 0.0, 0.005)[k % 3]
        integrate = k % 5 != 0
        assert _bits(ours.update(rates, sp, dt, integrate=integrate)) == _bits(ref.update(rates, sp, dt, integrate))
        if k % 500 == 499:
            ours.reset()
            ref.integral, ref.last = np.zeros(3), np.zeros(3)


def test_attitude_controller_matches_numpy() -> None:
    g = FlightGains()
    ours, kp, limit = AttitudeController(g), np.array(g.attitude_p), np.array(g.max_rate_rad_s)
    rng = np.random.default_rng(13)
    for k in range(2000):
        R, R_sp = (np.linalg.qr(rng.normal(size=(3, 3)))[0] for _ in range(2))
        if k % 10 == 0:
            R_sp = R.copy()  # zero error: signed zeros
        ff = float(rng.normal()) if k % 3 else 0.0
        rates = -kp * (0.5 * vee(R_sp.T @ R - R.T @ R_sp))
        rates[2] += ff
        assert _bits(ours.update(R, R_sp, ff)) == _bits(rates.clip(-limit, limit))
