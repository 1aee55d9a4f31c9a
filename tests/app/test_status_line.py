"""The status line a person reads (aet_rt/app/status.py): what it says, that it fits 120 columns, and that a task
is named only when it missed its rate."""

from __future__ import annotations

import math

import numpy as np

from aet_rt.app.status import STAMP_WIDTH, UNKNOWN, missed_rate, status_line, task_table
from aet_rt.devices.flight_telemetry import Battery
from aet_rt.runtime import SchedulerSnapshot
from aet_rt.runtime.stats import Percentiles, TaskSnapshot
from aet_rt.state import ArmShape, DeviceHealth, DeviceState, Fields, StateStore, UavEstimate, VehicleState

GROUPS = {"servos": ("servo_bus",), "imu": ("imu1", "imu2", "imu3"), "board": ("flight_board",),
          "odom": ("odometry",)}
NOMINAL = {"ekf": 1000.0, "speed": 500.0, "tension": 200.0, "geometric": 100.0, "position": 100.0, "publish": 31.25}
_TIMES = Percentiles(1000, 5e-6, 20e-6, 40e-6, 6e-6)


def task(name: str, runs: int | None = None, *, overruns: int = 0, skips: int = 0, enabled: bool = True,
         window_s: float = 1.0) -> TaskSnapshot:
    rate = NOMINAL[name]
    runs = round(rate * window_s) if runs is None else runs
    return TaskSnapshot(name=name, rate_hz=rate, enabled=enabled, runs=runs, skips=skips, overruns=overruns,
                        consecutive_overruns=0, max_consecutive_overruns=0, exceptions=0, consecutive_exceptions=0,
                        last_error=None, window_s=window_s, window_runs=runs, window_skips=skips,
                        window_overruns=overruns, achieved_hz=runs / window_s, lateness=_TIMES, exec_time=_TIMES)


def scheduler(*tasks: TaskSnapshot) -> SchedulerSnapshot:
    every = {t.name: t for t in tasks}
    table = tuple(every.get(name, task(name)) for name in NOMINAL)
    return SchedulerSnapshot(time=12.345, ticks=12345, skipped_ticks=0, window_s=1.0, window_ticks=1000,
                             window_skipped=0, tick_lateness=_TIMES, load=0.3, hook_errors=0, tasks=table)


def vehicle(*, flying: bool = True, health: DeviceState = DeviceState.OK) -> VehicleState:
    store = StateStore(6, 3)
    names = [n for names in GROUPS.values() for n in names]
    writer = store.claim("test", [Fields.UAV_ESTIMATE, Fields.ARM_SHAPE, *(Fields.health(n) for n in names)])
    for name in names:
        writer.publish(Fields.health(name), DeviceHealth(health if name == "imu2" else DeviceState.OK, {}), 1.0)
    if flying:
        estimate = UavEstimate(np.array([1.0, 0, 0, 0]), np.array([-0.014, 0.021, 1.523]), np.zeros(3),
                               attitude_healthy=True, odometry_lost=False)
        writer.publish(Fields.UAV_ESTIMATE, estimate, 12.3)
        alphas = np.radians([112.0, 8.0, 5.0])  # a 3-digit angle: the widest the arm reaches
        writer.publish(Fields.ARM_SHAPE, ArmShape(np.column_stack([-alphas, np.zeros(3)]), np.zeros((3, 2))), 12.3)
    return store.snapshot()


BATTERY = Battery(voltage_v=15.62, current_a=11.0, remaining=0.871, sensors_health=0, load=0.2)


def test_the_line_says_where_the_vehicle_is_and_fits_120_columns() -> None:
    line = status_line("hold/active", vehicle(), BATTERY, GROUPS, scheduler())
    assert line == "HOLD/ACTIVE  alt  1.52 m  pos -0.01 +0.02  arm α 112°  8°  5°  bat  87% 15.6 V  devices ok"
    assert STAMP_WIDTH + len(line) <= 120


def test_flags_follow_the_normal_fields_which_keep_their_columns() -> None:
    normal = status_line("hold/active", vehicle(), BATTERY, GROUPS, scheduler())
    flagged = status_line("hold/active", vehicle(health=DeviceState.DEGRADED), BATTERY, GROUPS,
                          scheduler(task("speed", 431)))
    fields = normal.removesuffix("devices ok")
    assert flagged == f"{fields}imu 2/3  LATE speed 431/500 Hz", flagged


def test_a_late_task_is_flagged_and_an_on_rate_one_is_not() -> None:
    assert missed_rate(task("speed", 431)) == "LATE speed 431/500 Hz"
    assert missed_rate(task("ekf", 1000, overruns=3, skips=2)) == "LATE ekf 1000/1000 Hz ovr 3 skip 2"
    assert missed_rate(task("ekf", enabled=False)) == "ekf DISABLED"
    assert missed_rate(task("ekf", 999)) is None
    assert missed_rate(task("publish", 31)) is None  # 31.25 Hz: 31 or 32 runs a second
    assert missed_rate(task("publish", 1, window_s=0.05)) is None  # a 50 ms window holds 1 or 2 of its runs
    line = status_line("idle/off", vehicle(), BATTERY, GROUPS, scheduler(task("tension", 150)))
    assert "LATE tension 150/200 Hz" in line
    assert "ekf" not in line and "speed" not in line and "publish" not in line


def test_unknown_values_render_as_a_dash_not_nan() -> None:
    battery = Battery(voltage_v=math.nan, current_a=math.nan, remaining=math.nan, sensors_health=0, load=0.0)
    for bat in (None, battery):
        line = status_line("init/off", vehicle(flying=False), bat, GROUPS, scheduler())
        assert "nan" not in line.lower(), line
        assert line == (f"INIT/OFF  alt     {UNKNOWN} m  pos     {UNKNOWN}     {UNKNOWN}  "
                        f"arm α  {UNKNOWN}°  {UNKNOWN}°  {UNKNOWN}°  bat   {UNKNOWN}%    {UNKNOWN} V  devices ok")


def test_a_missing_device_is_named() -> None:
    line = status_line("idle/off", vehicle(), BATTERY, {**GROUPS, "spare": ("spare_imu",)}, scheduler())
    assert line.endswith("bat  87% 15.6 V  spare absent"), line


def test_the_verbose_table_keeps_every_task_in_the_format_tools_parse() -> None:
    table = task_table(scheduler(task("speed", 431, overruns=2), task("ekf", enabled=False)))
    assert table.startswith("tasks ekf 1000Hz late p99 20µs ovr 0 skip 0 DISABLED | speed 431Hz late p99 20µs ovr 2")
    assert table.count(" | ") == len(NOMINAL) - 1
