"""Failsafes end to end: a fault injected in an emulator (real bytes), the detection, the mode reached, and when."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import pytest

from aet_rt.app.daemon import Daemon
from aet_rt.app.simulated import SimulatedVehicle, start_simulated_vehicle
from aet_rt.config import load_config
from aet_rt.control.modes import ArmMode, Event, EventKind
from aet_rt.runtime import VirtualClock, run_virtual

SIM = Path(__file__).resolve().parents[2] / "configs" / "sim.yaml"
FAULT_AT_S = 1.0


def _run(tmp_path: Path, inject: Callable[[SimulatedVehicle], None], seconds: float = 2.5) -> tuple[str, Daemon]:
    cfg = load_config(SIM)
    log_path = tmp_path / "run.log"
    holder: dict[str, object] = {}

    async def main() -> Daemon:
        clock = VirtualClock.current()

        async def sim(c):  # type: ignore[no-untyped-def]
            vehicle = await start_simulated_vehicle(c, seed=5)
            holder["vehicle"] = vehicle
            return vehicle.stop

        async def scenario(d: Daemon) -> None:
            await clock.sleep(0.3)
            d.handle(Event(EventKind.ARM_ACTIVE, "test", clock.now()))
            await clock.sleep(FAULT_AT_S - 0.3)
            inject(holder["vehicle"])  # type: ignore[arg-type]

        with log_path.open("w", encoding="utf-8") as log:
            daemon = Daemon(cfg, clock, log, sim_factory=sim, mission=scenario)
            await daemon.run(seconds)
        return daemon

    daemon = run_virtual(main())
    return log_path.read_text(encoding="utf-8"), daemon


def _time_of(text: str, fragment: str) -> float:
    for line in text.splitlines():
        if fragment in line:
            match = re.match(r"\[\s*([0-9.]+)s\]", line)
            assert match is not None
            return float(match.group(1))
    raise AssertionError(f"{fragment!r} not in log:\n{text}")


def test_unplugged_servo_relaxes_the_arm_within_the_detection_window(tmp_path: Path) -> None:
    def unplug(v: SimulatedVehicle) -> None:
        v.devices.servo(3).faults.unplugged = True

    text, daemon = _run(tmp_path, unplug)
    assert daemon.modes.arm is ArmMode.RELAX
    t = _time_of(text, "on servo_fault")
    # 5 missed replies at 500 Hz (10 ms) + one 32 ms failsafe evaluation period, from the fault at 1.0 s.
    assert FAULT_AT_S < t <= FAULT_AT_S + 0.01 + 0.04, text
    assert "servo 2: " in text and "missing replies" in text  # bus index 2 is servo id 3


def test_overload_bit_relaxes_the_arm(tmp_path: Path) -> None:
    text, daemon = _run(tmp_path, lambda v: v.devices.servo(2).force_overload())
    assert daemon.modes.arm is ArmMode.RELAX and "overload bit set" in text
    assert _time_of(text, "on servo_fault") <= FAULT_AT_S + 0.05


@pytest.mark.parametrize("disk", [1, 3])
def test_unplugged_imu_is_detected_as_stale(tmp_path: Path, disk: int) -> None:
    def unplug(v: SimulatedVehicle) -> None:
        v.devices.imus[disk].faults.unplugged = True

    text, _ = _run(tmp_path, unplug)
    t = _time_of(text, "failsafe imu_stale")
    assert f"[{disk - 1}]" in text.split("failsafe imu_stale")[1].splitlines()[0]
    assert FAULT_AT_S < t <= FAULT_AT_S + 0.1 + 0.04, text  # stale after 0.1 s + one evaluation period


def test_flight_board_link_loss_is_detected(tmp_path: Path) -> None:
    def silence(v: SimulatedVehicle) -> None:
        v.flight.board.faults.output_lost = True

    text, _ = _run(tmp_path, silence, seconds=4.0)
    t = _time_of(text, "no flight-board heartbeat")
    # 2 s after the last heartbeat (they come at 1 Hz, so 1–2 s after the fault) + one evaluation period.
    assert FAULT_AT_S + 1.0 <= t <= FAULT_AT_S + 2.0 + 0.04, text


def test_odometry_loss_is_detected(tmp_path: Path) -> None:
    def silence(v: SimulatedVehicle) -> None:
        v.flight.odometry.faults.output_lost = True

    text, _ = _run(tmp_path, silence)
    t = _time_of(text, "no odometry for")
    assert FAULT_AT_S + 0.3 <= t <= FAULT_AT_S + 0.3 + 0.04, text
