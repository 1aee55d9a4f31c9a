"""``write_calibration`` replaces vehicle.yaml atomically: a failed write leaves the old file whole."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from aet_rt.config.calibration import ArmCalibration
from aet_rt.kinematics.calibration_errors import CalibrationError
from aet_rt.kinematics.calibration_yaml import write_calibration

ROOT = Path(__file__).resolve().parents[2]


def _vehicle(tmp_path: Path) -> Path:
    path = tmp_path / "vehicle.yaml"
    path.write_text((ROOT / "configs" / "vehicle.yaml").read_text(encoding="utf-8"), encoding="utf-8")
    path.chmod(0o640)
    return path


def test_a_write_that_fails_midway_leaves_the_old_file_whole(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = _vehicle(tmp_path)
    before = path.read_text(encoding="utf-8")

    def no_space(fd: int) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", no_space)  # the disk fills as the new text is made durable
    with pytest.raises(CalibrationError, match=r"cannot write: .*No space left on device.*the file is unchanged"):
        write_calibration(path, ArmCalibration())
    assert path.read_text(encoding="utf-8") == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["vehicle.yaml"]  # no temporary file left


def test_the_new_file_replaces_the_old_with_its_mode_and_not_through_a_symlink(tmp_path: Path) -> None:
    path = _vehicle(tmp_path)
    inode = os.stat(path).st_ino
    write_calibration(path, ArmCalibration())
    assert "calibration:" in path.read_text(encoding="utf-8")
    assert os.stat(path).st_ino != inode and (os.stat(path).st_mode & 0o777) == 0o640
    elsewhere = tmp_path / "elsewhere.yaml"
    elsewhere.write_text("vehicle:\n  name: other\n", encoding="utf-8")
    link = tmp_path / "linked.yaml"
    link.symlink_to(elsewhere)
    write_calibration(link, ArmCalibration())
    assert elsewhere.read_text(encoding="utf-8") == "vehicle:\n  name: other\n" and not link.is_symlink()
