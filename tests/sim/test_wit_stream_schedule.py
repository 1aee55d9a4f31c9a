"""WitMotion streaming schedule on virtual time: one burst per period on an exact grid, a rate command restarts
the grid at the instant it is heard, RRATE off goes quiet."""

from __future__ import annotations

import asyncio
import itertools

import pytest

from aet_rt.config import AetConfig, load_config
from aet_rt.runtime import run_virtual
from protocols.witmotion import FrameType, OutputRate, encode_command, encode_output_rate, encode_unlock
from protocols.witmotion.registers import Register
from tests.sim.test_wit_emulator import CONFIG, imu_rig

BYTE_S = 10 / 230400
BURST_S = 4 * 11 * BYTE_S  # four 11-byte frames


@pytest.fixture(scope="module")
def cfg() -> AetConfig:
    return load_config(CONFIG)


def test_bursts_land_on_the_period_grid_and_a_rate_command_restarts_it(cfg: AetConfig) -> None:
    async def main() -> tuple[list[float], list[float]]:
        loop = asyncio.get_running_loop()
        async with imu_rig(cfg, rate=OutputRate.HZ_200) as rig:
            start = loop.time()
            before = [t - start for t, _ in await rig.listen(0.1)]
            rig.link.host.write(encode_unlock())
            await rig.listen(0.0031)  # between bursts (the last one read): the UART is idle when the command lands
            written = loop.time()
            rig.link.host.write(encode_output_rate(50.0))
            heard = written + 5 * BYTE_S
            after = [t - heard for t, _ in await rig.listen(0.1)]
            return before, after

    before, after = run_virtual(main())
    # 200 Hz: the first burst at the start, then every 5 ms, each arriving once its 44 bytes are through
    assert before == pytest.approx([BURST_S + 0.005 * k for k in range(len(before))], abs=1e-9)
    assert len(before) == 20
    # 50 Hz from the instant the command is heard: bursts at heard + 20 ms·k (+ wire time), none in between
    assert after[0] == pytest.approx(BURST_S, abs=1e-9)
    assert [b - a for a, b in itertools.pairwise(after)] == pytest.approx([0.02] * (len(after) - 1), abs=1e-9)
    assert len(after) == 5


def test_rate_off_goes_quiet_and_back_on_resumes_at_once(cfg: AetConfig) -> None:
    async def main() -> tuple[int, list[float]]:
        loop = asyncio.get_running_loop()
        async with imu_rig(cfg, types=(FrameType.ANGLE,)) as rig:
            rig.link.host.write(encode_unlock())
            rig.link.host.write(encode_command(Register.RRATE, OutputRate.OFF))
            await rig.listen(0.01)
            quiet = await rig.listen(0.3)
            rig.link.host.write(encode_output_rate(100.0))
            t0 = loop.time() + 5 * BYTE_S
            back = [t - t0 for t, _ in await rig.listen(0.05)]
            return len(quiet), back

    quiet, back = run_virtual(main())
    assert quiet == 0
    assert back == pytest.approx([11 * BYTE_S + 0.01 * k for k in range(5)], abs=1e-9)
