"""Hot reload: gains change in flight; ports, rates and invalid values refuse the whole plan."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

from aet_rt.config import load_config
from aet_rt.config.reload import (
    ChangeKind,
    ConfigFileWatcher,
    ConfigHolder,
    ReloadRefused,
    classify,
    plan_reload,
)

from .helpers import SIM, write


@pytest.fixture
def holder() -> ConfigHolder:
    return ConfigHolder(load_config(SIM))


def test_gain_change_accepted_and_applied(tmp_path: Path, holder: ConfigHolder) -> None:
    running = holder.current
    path = write(tmp_path, "new.yaml", "control:\n  arm:\n    length_gain_kgcm_per_mm: 0.8\nlogging:\n  level: DEBUG\n")
    plan = plan_reload(running, path)
    assert plan.accepted, plan.explain()
    assert {(c.path, c.old, c.new, c.kind) for c in plan.changes} == {
        ("control.arm.length_gain_kgcm_per_mm", running.control.arm.length_gain_kgcm_per_mm, 0.8, ChangeKind.IN_FLIGHT),
        ("logging.level", "INFO", "DEBUG", ChangeKind.IN_FLIGHT),
    }
    assert running.control.arm.length_gain_kgcm_per_mm != 0.8  # planning changes nothing
    new = plan.apply_to(holder)
    assert holder.current is new and holder.generation == 1
    assert new.control.arm.length_gain_kgcm_per_mm == 0.8
    assert "accepted, 2 change(s)" in plan.explain()


def test_port_change_refused_whole(tmp_path: Path, holder: ConfigHolder) -> None:
    running = holder.current
    path = write(
        tmp_path,
        "new.yaml",
        """
        control:
          arm:
            length_gain_kgcm_per_mm: 0.8
        devices:
          servo_bus:
            link: memory:other_bus
        """,
    )
    plan = plan_reload(running, path)
    assert not plan.accepted
    kinds = {c.path: c.kind for c in plan.changes}
    assert kinds == {
        "control.arm.length_gain_kgcm_per_mm": ChangeKind.IN_FLIGHT,
        "devices.servo_bus.link": ChangeKind.RESTART,
    }
    text = plan.explain()
    assert "REFUSED" in text and "need a restart" in text and "devices.servo_bus.link" in text
    assert "running config stays" in text
    with pytest.raises(ReloadRefused):
        plan.apply_to(holder)
    assert holder.current is running and holder.generation == 0


def test_invalid_value_refused_and_running_config_unchanged(tmp_path: Path, holder: ConfigHolder) -> None:
    running = holder.current
    path = write(
        tmp_path, "new.yaml", "control:\n  arm:\n    length_gain_kgcm_per_mm: -1\n    torque_kp_mm_s_per_kgcm: 6\n"
    )
    plan = plan_reload(running, path)
    assert not plan.accepted and plan.new is None and plan.issues
    bad = next(c for c in plan.changes if c.kind is ChangeKind.INVALID)
    assert bad.path == "control.arm.length_gain_kgcm_per_mm" and bad.new == -1
    assert bad.old == running.control.arm.length_gain_kgcm_per_mm
    assert "greater than or equal to 0" in bad.reason
    assert {c.path: c.kind for c in plan.changes} == {  # nothing the file leaves at its default shows up
        "control.arm.length_gain_kgcm_per_mm": ChangeKind.INVALID,
        "control.arm.torque_kp_mm_s_per_kgcm": ChangeKind.IN_FLIGHT,
    }
    assert f"{path}:" in bad.reason
    assert "invalid value" in plan.explain()
    with pytest.raises(ReloadRefused):
        plan.apply_to(holder)
    assert holder.current is running


def test_over_budget_file_refused(tmp_path: Path, holder: ConfigHolder) -> None:
    plan = plan_reload(holder.current, write(tmp_path, "new.yaml", "devices:\n  servo_bus:\n    baud: 500000\n"))
    assert not plan.accepted
    assert any("servo cycle" in i.message for i in plan.issues)


def test_syntax_error_refused(tmp_path: Path, holder: ConfigHolder) -> None:
    path = write(tmp_path, "new.yaml", "control: [\n", extends=None)
    plan = plan_reload(holder.current, path)
    assert not plan.accepted and "YAML syntax" in plan.explain()


def test_rate_change_needs_restart(tmp_path: Path, holder: ConfigHolder) -> None:
    path = write(tmp_path, "new.yaml", "loops:\n  tension: {rate_hz: 100}\n")
    plan = plan_reload(holder.current, path)
    assert not plan.accepted
    assert [(c.path, c.kind) for c in plan.changes] == [("loops.tension.rate_hz", ChangeKind.RESTART)]


def test_unchanged_file_is_a_no_op(holder: ConfigHolder) -> None:
    plan = plan_reload(holder.current, SIM)
    assert plan.accepted and not plan.changes and "no changes" in plan.explain()


def test_stale_plan_refused(tmp_path: Path, holder: ConfigHolder) -> None:
    first = plan_reload(holder.current, write(tmp_path, "a.yaml", "logging:\n  level: DEBUG\n"))
    second = plan_reload(holder.current, write(tmp_path, "b.yaml", "logging:\n  level: ERROR\n"))
    first.apply_to(holder)
    with pytest.raises(ReloadRefused, match="changed since"):
        second.apply_to(holder)
    assert holder.current.logging.level == "DEBUG"


@pytest.mark.parametrize(
    ("path", "kind"),
    [
        ("control.uav.tilt_limit_deg", ChangeKind.IN_FLIGHT),
        ("failsafes.imu_stale.after_s", ChangeKind.IN_FLIGHT),
        ("devices.servo_bus.servos[2].limits.torque_limit_permille", ChangeKind.IN_FLIGHT),
        ("devices.servo_bus.servos[2].id", ChangeKind.RESTART),
        ("devices.imus[0].baud", ChangeKind.RESTART),
        ("devices.flight_board.system_id", ChangeKind.RESTART),
        ("vehicle.name", ChangeKind.RESTART),
        ("loops.master_hz", ChangeKind.RESTART),
        ("logging.file", ChangeKind.RESTART),
        ("devices.flight_board.message_intervals.RAW_IMU", ChangeKind.RESTART),
        ("estimation.attitude.implementation", ChangeKind.RESTART),
    ],
)
def test_classification(path: str, kind: ChangeKind) -> None:
    assert classify(path)[0] is kind


class FakeStat:
    def __init__(self) -> None:
        self.files: dict[Path, tuple[int, int, int]] = {}

    def __call__(self, path: Path) -> SimpleNamespace:
        if path not in self.files:
            raise FileNotFoundError(path)
        mtime, size, ino = self.files[path]
        return SimpleNamespace(st_mtime_ns=mtime, st_size=size, st_ino=ino)


def test_watcher_polls_the_file_and_its_extends_chain(tmp_path: Path) -> None:
    base = write(tmp_path, "base.yaml", "logging:\n  level: INFO\n")
    child = write(tmp_path, "child.yaml", "control: {}\n", extends=base)
    stat = FakeStat()
    stat.files = {
        child.resolve(): (1, 10, 1),
        base.resolve(): (1, 10, 2),
        SIM.resolve(): (1, 10, 3),
        (SIM.parent / "vehicle.yaml").resolve(): (1, 10, 4),
    }
    watcher = ConfigFileWatcher(child, stat=stat)
    assert not watcher.poll()
    stat.files[base.resolve()] = (2, 11, 2)  # the extended file was edited
    assert watcher.poll()
    assert not watcher.poll()
    stat.files[child.resolve()] = (2, 10, 9)  # replaced by rename (new inode)
    assert watcher.poll()
    del stat.files[child.resolve()]  # deleted mid-edit
    assert watcher.poll()
