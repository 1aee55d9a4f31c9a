"""The HIL rig's paths: a private directory (0700, ours) or a refusal, lock files never followed through a
symlink, and the ``{hil_dir}`` default that aet-hil and aet-run of one user agree on."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from aet_rt.config import load_config
from aet_rt.config.links import default_hil_dir, expand_hil_dir
from aet_rt.hil.lock import lock_file_of, lock_path
from aet_rt.sim.backend import serve_symlink
from aet_rt.transport.paths import UnsafePath, ensure_private_dir

ROOT = Path(__file__).resolve().parents[2]
OTHER_UID = 54321
as_root = pytest.mark.skipif(os.getuid() != 0, reason="chown to another user needs root")


def test_a_missing_directory_is_made_0700(tmp_path: Path) -> None:
    lock = lock_path(tmp_path / "rig" / "servo_bus")
    try:
        assert (os.stat(tmp_path / "rig").st_mode & 0o777) == 0o700
        assert (os.stat(lock.lock_file).st_mode & 0o777) == 0o600
    finally:
        lock.release()


def test_a_directory_others_can_write_is_refused(tmp_path: Path) -> None:
    planted = tmp_path / "aet-hil"
    planted.mkdir()
    planted.chmod(0o777)  # as another user's `mkdir /tmp/aet-hil` under a permissive umask leaves it
    with pytest.raises(UnsafePath, match=r"aet-hil: refused: its mode is 0777, not 0700 \(chmod 700 "):
        lock_path(planted / "servo_bus")
    assert not lock_file_of(planted / "servo_bus").exists()


@as_root
def test_a_directory_of_another_user_is_refused(tmp_path: Path) -> None:
    planted = tmp_path / "aet-hil"
    planted.mkdir(mode=0o700)
    os.chown(planted, OTHER_UID, OTHER_UID)
    with pytest.raises(UnsafePath, match=rf"owned by uid {OTHER_UID}, not by us"):
        lock_path(planted / "servo_bus")
    with pytest.raises(UnsafePath, match=rf"owned by uid {OTHER_UID}"):
        serve_symlink(planted / "imu1", "/dev/pts/0")
    assert not os.path.lexists(planted / "imu1")


def test_a_symlinked_directory_is_refused(tmp_path: Path) -> None:
    real = ensure_private_dir(tmp_path / "real")
    (tmp_path / "aet-hil").symlink_to(real)
    with pytest.raises(UnsafePath, match="it is a symlink"):
        lock_path(tmp_path / "aet-hil" / "servo_bus")


@as_root
def test_a_directory_below_one_others_can_rename_is_refused(tmp_path: Path) -> None:
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)  # not sticky: anyone may rename our directory away and put theirs in its place
    with pytest.raises(UnsafePath, match="writable by others and not sticky"):
        ensure_private_dir(shared / "aet-hil")
    shared.chmod(0o1777)  # as /tmp
    ensure_private_dir(shared / "aet-hil-2")


def test_a_planted_lock_symlink_is_refused_and_its_target_untouched(tmp_path: Path) -> None:
    directory = ensure_private_dir(tmp_path / "rig")
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    lock_file_of(directory / "servo_bus").symlink_to(victim)
    with pytest.raises(UnsafePath, match=rf"\.servo_bus\.lock: refused: a symlink \(to {victim}\)"):
        lock_path(directory / "servo_bus")
    assert victim.read_text() == "precious\n"


def test_the_lock_descriptor_is_not_inherited(tmp_path: Path) -> None:
    lock = lock_path(ensure_private_dir(tmp_path / "rig") / "imu1")
    try:
        assert not os.get_inheritable(lock.fd)
    finally:
        lock.release()


def test_hil_dir_is_the_session_runtime_dir_else_a_per_user_temp_dir(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XDG_RUNTIME_DIR", "/run/user/1000")
    assert default_hil_dir() == "/run/user/1000/aet-hil"
    assert expand_hil_dir("pty:{hil_dir}/servo_bus") == "pty:/run/user/1000/aet-hil/servo_bus"
    monkeypatch.delenv("XDG_RUNTIME_DIR")
    assert default_hil_dir().endswith(f"aet-hil-{os.getuid()}")


def test_hil_yaml_serves_and_opens_the_same_paths_in_the_private_dir(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("XDG_RUNTIME_DIR", "/run/user/1000")
    cfg = load_config(ROOT / "configs" / "hil.yaml")
    assert cfg.devices is not None and cfg.hil is not None
    assert cfg.devices.servo_bus.link == "pty:/run/user/1000/aet-hil/servo_bus"
    assert cfg.hil.serve.servo_bus == cfg.devices.servo_bus.link
    assert [i.link for i in cfg.devices.imus] == [cfg.hil.serve.imus[d] for d in (1, 2, 3)]


def test_directories_made_above_the_served_one_are_private_too(tmp_path: Path) -> None:
    ensure_private_dir(tmp_path / "hil" / "rig2")
    assert (os.stat(tmp_path / "hil").st_mode & 0o777) == 0o700
    ensure_private_dir(tmp_path / "hil")
