"""The board's two MAVLink links (TELEM1 companion, TELEM2 ground station), on virtual time over memory links:
streams per link, replies to the sender only, routing between the links, and a GCS watching offboard flight."""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from typing import Any

from aet_rt.runtime import VirtualClock, run_virtual
from aet_rt.sim.flight_board.modes import Px4Main
from aet_rt.transport import MemoryLink
from protocols.mavlink import dialect
from tests.sim.flight_board_rig import BoardBench, GroundStation

D: Any = dialect
COMPANION = (1, D.MAV_COMP_ID_ONBOARD_COMPUTER)


def two_links(body: Callable[[BoardBench, GroundStation], Awaitable[None]]) -> None:
    """``b.gcs`` is the companion on TELEM1 (system 1, component 191); the second station is a GCS (255, 190)."""

    async def main() -> None:
        clock = VirtualClock.current()
        gcs_link = MemoryLink("gcs")
        await gcs_link.open()
        bench = BoardBench(clock)
        bench.gcs = GroundStation(bench.link.host, clock, system=COMPANION[0], component=COMPANION[1])
        bench.board.add_link(gcs_link.device, "gcs")
        gcs = GroundStation(gcs_link.host, clock)
        async with bench:
            task = asyncio.create_task(gcs.run())
            try:
                await body(bench, gcs)
            finally:
                task.cancel()
        await gcs_link.close()

    run_virtual(main())


def test_both_links_get_heartbeats_and_telemetry_each_with_its_own_sequence() -> None:
    async def body(b: BoardBench, gcs: GroundStation) -> None:
        await b.clock.sleep(3.0)
        for station in (b.gcs, gcs):
            assert 3 <= len(station.of("HEARTBEAT")) <= 4
            assert len(station.of("ATTITUDE")) > 10
            assert station.codec.counters.lost == 0  # each link numbers its own frames: no gaps seen
        assert b.board.links[1].counters.sent > 0

    two_links(body)


def test_message_interval_applies_to_the_link_that_asked() -> None:
    async def body(b: BoardBench, gcs: GroundStation) -> None:
        await b.clock.sleep(0.5)
        assert await gcs.command(D.MAV_CMD_SET_MESSAGE_INTERVAL, D.MAVLINK_MSG_ID_ATTITUDE, 500_000) == 0
        since = b.clock.now() + 0.01
        await b.clock.sleep(2.0)
        assert 3 <= len(gcs.of("ATTITUDE", since)) <= 5
        assert len(b.gcs.of("ATTITUDE", since)) > 20  # the companion's stream is untouched
        assert not b.gcs.of("COMMAND_ACK")  # the ACK went to the sender only

    two_links(body)


def test_a_command_is_acked_to_its_sender_only() -> None:
    async def body(b: BoardBench, gcs: GroundStation) -> None:
        await b.clock.sleep(0.5)
        assert await b.gcs.arm() == D.MAV_RESULT_ACCEPTED
        await b.clock.sleep(0.2)
        assert not gcs.of("COMMAND_ACK")
        assert await gcs.arm(False) == D.MAV_RESULT_ACCEPTED
        await b.clock.sleep(0.2)
        assert len(b.gcs.of("COMMAND_ACK")) == 1

    two_links(body)


def test_gcs_reads_parameters_without_flooding_the_companion() -> None:
    async def body(b: BoardBench, gcs: GroundStation) -> None:
        await b.clock.sleep(0.2)
        gcs.send(D.MAVLink_param_request_list_message(1, 1))
        await b.clock.sleep(1.0)
        values = gcs.of("PARAM_VALUE")
        assert len(values) == len(b.board.params) == values[0].param_count
        assert not b.gcs.of("PARAM_VALUE")

    two_links(body)


def test_broadcasts_are_forwarded_and_addressed_messages_follow_their_target() -> None:
    async def body(b: BoardBench, gcs: GroundStation) -> None:
        b.gcs.send(D.MAVLink_heartbeat_message(D.MAV_TYPE_ONBOARD_CONTROLLER, D.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3))
        gcs.send(D.MAVLink_heartbeat_message(D.MAV_TYPE_GCS, D.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3))
        await b.clock.sleep(0.1)
        seen = [m for m in gcs.of("HEARTBEAT") if (m.get_srcSystem(), m.get_srcComponent()) == COMPANION]
        assert len(seen) == 1 and seen[0].type == D.MAV_TYPE_ONBOARD_CONTROLLER
        assert any(m.get_srcSystem() == 255 for m in b.gcs.of("HEARTBEAT"))
        # addressed to the companion: forwarded there, not handled by the board (no ACK from it)
        gcs.send(D.MAVLink_command_long_message(*COMPANION, D.MAV_CMD_REQUEST_MESSAGE, 0, 0, 0, 0, 0, 0, 0, 0))
        # addressed to a system nobody has heard: dropped
        gcs.send(D.MAVLink_command_long_message(42, 1, D.MAV_CMD_REQUEST_MESSAGE, 0, 0, 0, 0, 0, 0, 0, 0))
        await b.clock.sleep(0.1)
        forwarded = b.gcs.of("COMMAND_LONG")
        assert [(m.target_system, m.target_component, m.get_srcSystem()) for m in forwarded] == [(*COMPANION, 255)]
        assert not gcs.of("COMMAND_ACK")

    two_links(body)


def test_gcs_sees_the_companions_offboard_flight() -> None:
    async def body(b: BoardBench, gcs: GroundStation) -> None:
        up = D.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, D.MAV_FRAME_LOCAL_NED, 0b0000_1111_1111_1000, 0, 0, -1.5, 0, 0, 0, 0, 0, 0, 0, 0
        )
        for _ in range(20):  # > 2 Hz before the switch, as PX4 wants
            b.gcs.send(up)
            await b.clock.sleep(0.05)
        assert await b.gcs.set_mode_px4(Px4Main.OFFBOARD) == D.MAV_RESULT_ACCEPTED
        assert await b.gcs.arm() == D.MAV_RESULT_ACCEPTED
        for _ in range(80):
            b.gcs.send(up)
            await b.clock.sleep(0.05)
        hb = gcs.of("HEARTBEAT")[-1]
        assert hb.custom_mode == Px4Main.OFFBOARD << 16 and hb.base_mode & D.MAV_MODE_FLAG_SAFETY_ARMED
        assert gcs.of("LOCAL_POSITION_NED")[-1].z < -0.5  # climbing to the companion's 1.5 m
        assert not gcs.of("COMMAND_ACK")

    two_links(body)
