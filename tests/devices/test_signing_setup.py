"""Signing material: the config's rules, the key file's rights, the replay timestamp kept across restarts."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from pydantic import ValidationError

from aet_rt.config.devices import OdometryConfig
from aet_rt.config.devices import SigningConfig as Section
from aet_rt.devices.signing import LinkSigning, SigningSetupError, read_key, read_stamp, state_path, write_stamp
from protocols.mavlink import signing_timestamp
from tests.devices.fake_autopilot import write_key

KEY = bytes(range(32))
UNIX_T0 = 1_750_000_000.0


def test_a_key_means_every_frame_signed_and_no_key_means_no_require_signed(tmp_path: Path) -> None:
    key = write_key(tmp_path, KEY)
    assert Section(enabled=True, key_file=key).require_signed is None  # left out: on
    loaded = LinkSigning.load(Section(enabled=True, key_file=key), "fb", lambda: UNIX_T0)
    assert loaded is not None and loaded.policy.require_signed
    with pytest.raises(ValidationError, match="allow_unsigned"):
        Section(enabled=True, key_file=key, require_signed=False)
    with pytest.raises(ValidationError, match="require_signed needs a key"):
        Section(require_signed=True)
    with pytest.raises(ValidationError, match="key_hex"):  # keys are never inline any more
        Section.model_validate({"enabled": True, "key_hex": KEY.hex()})
    with pytest.raises(ValidationError, match="not enabled"):
        Section(key_file=key)
    with pytest.raises(ValidationError, match="NOT_A_MESSAGE"):
        Section(enabled=True, key_file=key, allow_unsigned=("NOT_A_MESSAGE",))
    assert OdometryConfig(link="udp:127.0.0.1:14560", signing=Section(enabled=True, key_file=key)).signing.enabled


@pytest.mark.parametrize("mode", [0o640, 0o604, 0o660, 0o644])
def test_a_key_others_can_read_is_refused(tmp_path: Path, mode: int) -> None:
    key = Path(write_key(tmp_path, KEY))
    key.chmod(mode)
    with pytest.raises(SigningSetupError, match=f"mode {mode:04o} lets others in"):
        read_key(key)
    key.chmod(0o400)
    assert read_key(key) == KEY


def test_a_symlinked_or_foreign_key_is_refused(tmp_path: Path) -> None:
    key = Path(write_key(tmp_path, KEY))
    link = tmp_path / "link.key"
    link.symlink_to(key)
    with pytest.raises(SigningSetupError, match="symbolic link"):
        read_key(link)
    if os.geteuid() == 0:  # root can hand the file to another user and see it refused
        os.chown(key, 65534, -1)
        with pytest.raises(SigningSetupError, match="owned by uid 65534"):
            read_key(key)


def test_replay_timestamp_starts_at_max_of_stored_and_clock_and_is_saved_atomically(tmp_path: Path) -> None:
    section = Section(enabled=True, key_file=write_key(tmp_path, KEY), state_save_period_s=10.0)
    state = state_path(section, "flight_board")
    assert state == tmp_path / "mavlink.key.flight_board.timestamp"
    ahead = signing_timestamp(UNIX_T0) + 10**9  # a previous run stamped far past today's clock
    write_stamp(state, ahead)
    assert state.stat().st_mode & 0o777 == 0o600
    loaded = LinkSigning.load(section, "flight_board", lambda: UNIX_T0)
    assert loaded is not None and loaded.policy.timestamp() == ahead + 1  # never re-uses a stamp sent before
    behind = LinkSigning.load(section, "flight_board", lambda: UNIX_T0 + 20_000)  # the clock is ahead now
    assert behind is not None and behind.policy.timestamp() == signing_timestamp(UNIX_T0 + 20_000)
    # At a bounded cadence: the first tick saves, the next within the period does not.
    loaded.tick(0.0, ahead + 5)
    loaded.tick(9.9, ahead + 7)
    assert read_stamp(state) == ahead + 5 and loaded.saves == 1
    loaded.tick(10.0, ahead + 9)
    assert read_stamp(state) == ahead + 9 and loaded.saves == 2
    assert not list(tmp_path.glob(".*tmp"))  # the temporary file was renamed over the state file


def test_a_state_file_others_can_write_or_not_a_number_is_refused(tmp_path: Path) -> None:
    section = Section(enabled=True, key_file=write_key(tmp_path, KEY), state_dir=str(tmp_path / "state"))
    state = state_path(section, "odometry")
    state.parent.mkdir(mode=0o700)
    state.write_text("123\n")
    state.chmod(0o666)
    with pytest.raises(SigningSetupError, match="lets others in"):
        LinkSigning.load(section, "odometry", lambda: UNIX_T0)
    state.chmod(0o600)
    state.write_text("soon\n")
    with pytest.raises(SigningSetupError, match="not a timestamp"):
        LinkSigning.load(section, "odometry", lambda: UNIX_T0)


def test_a_failed_save_is_counted_and_the_link_goes_on(tmp_path: Path) -> None:
    section = Section(enabled=True, key_file=write_key(tmp_path, KEY), state_dir=str(tmp_path / "gone"))
    loaded = LinkSigning.load(section, "fb", lambda: UNIX_T0)
    assert loaded is not None
    assert not loaded.save(10**12)
    assert loaded.save_errors == 1 and loaded.last_error is not None and "gone" in loaded.last_error
