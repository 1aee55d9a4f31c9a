"""ArmResponseModel against closed-form answers: the second-order ramp response, play, gravity sag, rate."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aet_rt.control.arm_response import ArmResponse, ArmResponseModel
from aet_rt.kinematics.shape import ArmConfiguration

RHO = 0.024


def _shape(d_m: np.ndarray) -> ArmConfiguration:
    d = np.asarray(d_m).reshape(3, 2)
    return ArmConfiguration(-np.diff(np.vstack([np.zeros((1, 2)), d]), axis=0) / RHO)


def _ramp_response(t: float, rate: float, f_hz: float, zeta: float) -> float:
    """x(t) for ẍ = ω²(r·t − x) − 2ζω·ẋ from rest."""
    w = 2 * math.pi * f_hz
    wd = w * math.sqrt(1 - zeta**2)
    decay = math.exp(-zeta * w * t)
    transient = decay * ((2 * zeta / w) * math.cos(wd * t) + (2 * zeta**2 - 1) / wd * math.sin(wd * t))
    return rate * (t - 2 * zeta / w + transient)


@pytest.mark.parametrize("dt", [0.01, 0.002])
def test_ramp_follows_the_closed_form_at_any_rate(dt: float) -> None:
    resp = ArmResponse(natural_frequency_hz=3.0, damping_ratio=0.7, backlash_m=0.0)
    model = ArmResponseModel(_shape, resp)
    rate_d = 0.01  # m/s on motor 1 (section 1 only): w rate = −rate_d/ρ
    model.update(np.zeros(6), dt)
    for k in range(1, round(1.5 / dt) + 1):
        shape = model.update(np.array([rate_d * k * dt, 0, rate_d * k * dt, 0, rate_d * k * dt, 0]), dt)
    expected = _ramp_response(1.5, -rate_d / RHO, 3.0, 0.7)
    assert np.asarray(shape.w)[0, 0] == pytest.approx(expected, rel=1e-9, abs=1e-12)
    assert np.allclose(np.asarray(shape.w)[1:], 0.0, atol=1e-12)  # distal sections see no own displacement
    # the steady lag of a ramp is 2ζ/ω seconds of the input
    assert expected == pytest.approx(-rate_d / RHO * (1.5 - 2 * 0.7 / (2 * math.pi * 3.0)), rel=2e-3)


def test_play_hides_a_reversal_smaller_than_the_backlash() -> None:
    model = ArmResponseModel(_shape, ArmResponse(backlash_m=0.001))
    model.update(np.zeros(6), 0.01)
    for _ in range(300):
        before = model.update(np.array([0.005, 0, 0, 0, 0, 0]), 0.01)
    for _ in range(300):
        after = model.update(np.array([0.0042, 0, 0, 0, 0, 0]), 0.01)  # back by 0.8 mm < 1 mm of play
    assert np.allclose(np.asarray(after.w), np.asarray(before.w), atol=1e-12)
    assert np.asarray(before.w)[0, 0] == pytest.approx(-(0.005 - 0.0005) / RHO, rel=1e-6)


def test_lateral_gravity_droops_every_section() -> None:
    model = ArmResponseModel(_shape, ArmResponse(backlash_m=0.0, gravity_sag_rad_per_g=0.02))
    g = np.array([0.5, -0.2, math.sqrt(1 - 0.29)])
    for _ in range(500):
        shape = model.update(np.zeros(6), 0.01, g)
    assert np.allclose(np.asarray(shape.w), np.tile([0.02 * 0.2, 0.02 * 0.5], (3, 1)), atol=1e-9)


def test_bad_input_is_refused() -> None:
    model = ArmResponseModel(_shape, ArmResponse())
    with pytest.raises(ValueError):
        model.update(np.full(6, np.nan), 0.01)
    with pytest.raises(ValueError):
        model.update(np.zeros(6), -1.0)
    with pytest.raises(ValueError):
        ArmResponse(natural_frequency_hz=0.0)


def test_identified_response_follows_the_simulated_arm() -> None:
    """The simulator's arm under the cascade: the model's shape stays within 0.7° where the encoders' lead by >2°."""
    from aet_rt.control.arm_response import SIM_ARM_RESPONSE
    from tools.experiments.arm_response_id import excitation
    from tools.experiments.cosim import CoSim

    sim = CoSim()
    sim.world.bench = True
    model = sim.world.model
    response = ArmResponseModel(lambda d: model.shape_from_motors(d * 1e3), SIM_ARM_RESPONSE)
    errors: dict[str, list[float]] = {"model": [], "encoders": []}

    def arm_setpoint(t: float) -> None:
        sim.arm.desired_shape = excitation(t + 5.0)  # a fast stretch of the identification signal

    def tick(s: CoSim) -> None:
        d = s.arm.encoder_d_m()
        truth = np.asarray(s.world.shape.w)
        modelled = np.asarray(response.update(d, 0.01, np.array([0.0, 0.0, 1.0])).w)
        errors["model"].append(float(np.abs(modelled - truth).max()))
        errors["encoders"].append(float(np.abs(np.asarray(model.shape_from_motors(d * 1e3).w) - truth).max()))

    sim.arm_setpoint, sim.on_tick = arm_setpoint, tick
    sim.run(4.0)
    settled = slice(100, None)  # the set-point starts away from the straight arm: skip the first second's jump
    assert math.degrees(max(errors["encoders"][settled])) > 2.0
    # play acts on the physics' own reel variables, the model's on the encoders': ~0.5° worst on section 3
    assert math.degrees(max(errors["model"][settled])) < 0.7
    assert math.degrees(float(np.mean(errors["model"][settled]))) < 0.25
