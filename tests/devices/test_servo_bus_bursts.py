"""Replies that reach StsIo as one burst (one callback with each frame's arrival instant) must give exactly what
one callback per reply gives: outcomes, arrival stamps, health counters, and the instant each cycle completes,
also when replies are missing, damaged, late past their deadline or late into the next cycle."""

from __future__ import annotations

import asyncio
from typing import Any

import pytest

from aet_rt.runtime import run_virtual
from protocols.sts import Instruction

from .scripted import Fault, ServoRig

# (cycle, servo id, fault): a missing reply first, in the middle and last; damaged and wrong-length replies; replies
# late inside their margin, past their deadline (later replies overtake nothing: they queue behind it on the wire),
# and late by most of a cycle (it lands in the next cycle's window and must be refused there).
_SCRIPT: list[tuple[int, int, Fault]] = [
    (1, 1, Fault(drop=True, times=1)),
    (2, 3, Fault(drop=True, times=1)),
    (3, 6, Fault(drop=True, times=1)),
    (4, 2, Fault(corrupt=True, times=1)),
    (5, 4, Fault(length_delta=-1, times=1)),
    (6, 5, Fault(delay_s=0.0002, times=1)),
    (7, 2, Fault(delay_s=0.0005, times=1)),
    (8, 4, Fault(delay_s=0.0012, times=1)),
    (9, 1, Fault(drop=True, times=1)),
    (9, 2, Fault(drop=True, times=1)),
    (10, 6, Fault(delay_s=0.0016, times=1)),
    (11, 3, Fault(corrupt=True, times=1)),
    (11, 4, Fault(delay_s=0.0004, times=1)),
]


def _scenario(burst: bool, echo: bool) -> tuple[list[Any], int]:
    async def main() -> tuple[list[Any], int]:
        loop = asyncio.get_running_loop()
        async with ServoRig(burst=burst, echo=echo) as rig:
            for sid, servo in rig.servos.items():
                servo.set_present(position=100 * sid, speed=-10 * sid, load=-50 * sid)
            completed: list[float] = []
            publish = rig.bus._publish_cycle

            def stamped_publish() -> None:
                completed.append(loop.time())
                publish()

            rig.bus._publish_cycle = stamped_publish  # type: ignore[method-assign]
            rig.start()
            out: list[Any] = []
            for cycle in range(14):
                for when, sid, fault in _SCRIPT:
                    if when == cycle:
                        rig.fake.faults[sid] = Fault(**{**fault.__dict__, "only": Instruction.SYNC_READ})
                for sid, servo in rig.servos.items():
                    servo.set_present(position=100 * sid + cycle)
                await rig.cycles(1)
                snap = rig.store.snapshot()
                out.append([(s.stamp, s.value.stale, s.value.position_rad) for s in snap.servos])
            out.append(completed)
            out.append([rig.bus.servo_health(k).counters for k in range(6)])
            out.append(rig.bus.health().counters)
            out.append(rig.bus.cycles)
            return out, rig.fake.bursts

    return run_virtual(main())


@pytest.mark.parametrize("echo", [False, True])
def test_burst_and_per_reply_delivery_give_the_same_cycles(echo: bool) -> None:
    per_reply, no_bursts = _scenario(burst=False, echo=echo)
    bursts, n_bursts = _scenario(burst=True, echo=echo)
    assert no_bursts == 0 and n_bursts >= 12  # the burst path was taken (not where the first reply is faulted)
    assert bursts == per_reply
    counters = per_reply[-2]
    assert {"missing", "corrupt", "wrong_length", "late"} <= set(counters)  # every fault kind did bite
    assert any(stale for row in per_reply[:14] for _, stale, _ in row)


@pytest.mark.parametrize("echo", [True, False])
def test_one_reply_timer_per_cycle_not_one_per_reply(echo: bool) -> None:
    """A healthy cycle on a burst link sets one reply deadline timer, when the collect starts (this fake's reader
    task has not heard the request yet), not one per reply: when it fires it finds the burst on the wire and
    leaves the rest to the burst's delivery. (The sim's emulator hears the request in the same callback as the
    echo, so on the sim's bus the echo's delivery already sees the burst and no timer is set at all.)"""

    async def main() -> int:
        loop = asyncio.get_running_loop()
        armed = 0
        call_at = loop.call_at

        def counting_call_at(when: float, callback: Any, *args: Any, **kwargs: Any) -> asyncio.TimerHandle:
            nonlocal armed
            armed += getattr(callback, "__name__", "") == "_expire"
            return call_at(when, callback, *args, **kwargs)

        async with ServoRig(burst=True, echo=echo) as rig:
            rig.start()
            await rig.cycles(2)
            loop.call_at = counting_call_at  # type: ignore[method-assign]
            await rig.cycles(10)
            assert rig.bus.health().counters.get("missing", 0) == 0
            rig.fake.faults[3] = Fault(drop=True, times=1, only=Instruction.SYNC_READ)
            before = armed
            await rig.cycles(1)
            assert rig.bus.health().counters["missing"] == 1
            return before

    assert run_virtual(main()) == 10
