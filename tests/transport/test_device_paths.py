"""A link path is opened only if it leads to the device it should: a pty (of ours) for ``pty:``, a character
device for ``serial:``; a planted symlink to anything else is refused naming the path and what it points to."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from aet_rt.transport import OpenFailed, PtyLink, PtyPair, SerialLink
from aet_rt.transport.paths import UnsafeDevicePath

OTHER_UID = 54321
as_root = pytest.mark.skipif(os.getuid() != 0, reason="chown to another user needs root")


@pytest.mark.asyncio
async def test_a_pty_path_that_is_a_symlink_to_a_regular_file_is_refused(tmp_path: Path) -> None:
    target = tmp_path / "servo_log.bin"
    target.write_bytes(b"")
    link = tmp_path / "servo_bus"
    link.symlink_to(target)
    with pytest.raises(UnsafeDevicePath, match=rf"{link}: cannot open: not a pty: a regular file \(it points to "
                                               rf"{target}\)") as caught:
        await PtyLink(str(link), 1_000_000).open()
    assert isinstance(caught.value, OpenFailed) and caught.value.target == str(target)


@pytest.mark.asyncio
async def test_a_serial_path_that_is_a_symlink_to_a_directory_is_refused(tmp_path: Path) -> None:
    link = tmp_path / "ttyUSB0"
    link.symlink_to(tmp_path)
    with pytest.raises(UnsafeDevicePath, match=r"not a serial device: a directory"):
        await SerialLink(str(link), 115200).open()


@pytest.mark.asyncio
async def test_a_pty_path_to_a_character_device_that_is_no_pty_is_refused(tmp_path: Path) -> None:
    link = tmp_path / "imu1"
    link.symlink_to("/dev/null")
    with pytest.raises(UnsafeDevicePath, match=r"not a pty: a character device of another kind \(it points to "
                                               r"/dev/null\)"):
        await PtyLink(str(link), 230400).open()


@pytest.mark.asyncio
async def test_a_symlink_of_ours_to_a_pty_of_ours_opens(tmp_path: Path) -> None:
    async with PtyPair(230400) as pair:
        link = tmp_path / "imu2"
        link.symlink_to(pair.slave_path)
        client = PtyLink(str(link), 230400)
        await client.open()
        await client.close()


@as_root
@pytest.mark.asyncio
async def test_a_symlink_planted_by_another_user_is_refused(tmp_path: Path) -> None:
    async with PtyPair(230400) as pair:
        link = tmp_path / "servo_bus"
        link.symlink_to(pair.slave_path)
        os.lchown(link, OTHER_UID, OTHER_UID)
        with pytest.raises(UnsafeDevicePath, match=rf"{link} is a symlink made by uid {OTHER_UID}"):
            await PtyLink(str(link), 1_000_000).open()


@as_root
@pytest.mark.asyncio
async def test_a_pty_of_another_user_is_refused(tmp_path: Path) -> None:
    async with PtyPair(230400) as pair:  # their emulator's pty, as another user's aet-hil would serve it
        os.chown(pair.slave_path, OTHER_UID, -1)
        with pytest.raises(UnsafeDevicePath, match=rf"a pty of another user \(uid {OTHER_UID}\)"):
            await PtyLink(pair.slave_path, 230400).open()
