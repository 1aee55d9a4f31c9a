"""Issue #6 end to end: hovering while the arm swings, through the byte-level stack on the virtual clock.

The daemon flies the demo (its swing shortened to 4 s, which loads the airframe harder than the 8 s default)
against the simulated vehicle; the World's truth gives the airframe's tilt and drift during the swing. With the
arm feed-forward the tilt stays inside the issue's ±2°; without it the same swing tilts the airframe several
times more (2.5° here) and drifts it ~0.3 m.
"""

from __future__ import annotations

from typing import Any

import pytest

from tools.experiments.runtime_hover_swing import GOAL_DEG, fly, summary

pytestmark = [pytest.mark.slow, pytest.mark.timeout(300)]  # two ~20 s runs; more on a loaded machine
SWING_S = 4.0
SECONDS = 8.2  # the swing starts ~4.1 s in (board ready, take-off): stop when it ends


@pytest.fixture(scope="module")
def with_ff() -> dict[str, Any]:
    return summary(fly(True, SECONDS, swing_s=SWING_S))


@pytest.fixture(scope="module")
def without_ff() -> dict[str, Any]:
    return summary(fly(False, SECONDS, swing_s=SWING_S))


def test_feed_forward_keeps_the_hover_within_two_degrees(with_ff: dict[str, Any]) -> None:
    assert with_ff["samples"] >= 300 and with_ff["peak_alpha_deg"] > 25.0  # the swing was flown, and large
    assert with_ff["max_tilt_deviation_deg"] <= GOAL_DEG
    assert with_ff["max_horizontal_deviation_m"] <= 0.1


def test_feed_forward_beats_none(with_ff: dict[str, Any], without_ff: dict[str, Any]) -> None:
    assert without_ff["samples"] >= 300 and without_ff["peak_alpha_deg"] > 25.0
    assert with_ff["max_tilt_deviation_deg"] < 0.5 * without_ff["max_tilt_deviation_deg"]
    assert with_ff["rms_tilt_deg"] < 0.5 * without_ff["rms_tilt_deg"]
    assert with_ff["max_horizontal_deviation_m"] < 0.5 * without_ff["max_horizontal_deviation_m"]
