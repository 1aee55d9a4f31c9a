"""The operator interface over TCP on the virtual clock: commands validated, refusals change nothing."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

from aet_rt.app.daemon import Daemon
from aet_rt.app.operator import OperatorInterface
from aet_rt.app.simulated import start_simulated_vehicle
from aet_rt.config import load_config
from aet_rt.runtime import VirtualClock, run_virtual

SIM = Path(__file__).resolve().parents[2] / "configs" / "sim.yaml"


def test_commands_are_validated_and_refusals_keep_the_state(tmp_path: Path) -> None:
    cfg = load_config(SIM)
    replies: list[dict[str, object]] = []
    log = (tmp_path / "op.log").open("w", encoding="utf-8")

    async def main() -> None:
        clock = VirtualClock.current()

        async def sim(c):  # type: ignore[no-untyped-def]
            vehicle = await start_simulated_vehicle(c, seed=3)
            return vehicle.stop

        daemon = Daemon(cfg, clock, log, sim_factory=sim)
        op = OperatorInterface(daemon, 0)

        async def drive(d: Daemon) -> None:
            server = asyncio.create_task(op.serve())
            await clock.sleep(0.3)
            for line in (b'{"cmd": "status"}', b'{"cmd": "mode", "mode": "takeoff"}', b'not json',
                         b'{"cmd": "shape", "alpha_deg": [20, 10, 0], "beta_deg": [0, 0, 0]}',
                         b'{"cmd": "shape", "alpha_deg": [150, 10, 0], "beta_deg": [0, 0, 0]}',
                         b'{"cmd": "arm_mode", "mode": "active"}',
                         b'{"cmd": "tip_pose", "position_m": [0.0, 0.0, 0.6], "tool_axis": [0, 0, 1]}',
                         b'{"cmd": "disk_attitude", "disk": 1, "pitch_deg": 10, "roll_deg": 0}'):
                replies.append(json.loads(await op.execute(line)))
            d.request_stop("test done")
            server.cancel()
            await asyncio.gather(server, return_exceptions=True)

        daemon.mission = drive
        await daemon.run(5.0)

    run_virtual(main())
    log.close()
    ok = [r["ok"] for r in replies]
    assert ok == [True, False, False, True, False, True, True, True], replies
    assert "not allowed in vehicle mode 'idle'" in str(replies[1]["error"])  # takeoff before arming: refused
    assert "not JSON" in str(replies[2]["error"])
    assert "limits" in str(replies[4]["error"])
    assert replies[3]["mode"] == "idle"  # the refused takeoff changed nothing
