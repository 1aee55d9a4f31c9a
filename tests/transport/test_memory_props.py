"""Properties of the memory wire for arbitrary writes and splits: nothing lost or reordered, each read returns
exactly when the last byte it holds has crossed the wire."""

from __future__ import annotations

import asyncio

from hypothesis import given, settings
from hypothesis import strategies as st

from aet_rt.transport import MemoryLink, split_at
from tests.transport.vloop import run_virtual

writes = st.lists(st.binary(min_size=1, max_size=40), min_size=1, max_size=12)
gaps = st.lists(st.sampled_from([0.0, 0.0, 1e-5, 3e-4]), min_size=12, max_size=12)
cuts = st.lists(st.integers(min_value=1, max_value=39), max_size=4)


@settings(max_examples=60, deadline=None)
@given(writes=writes, gaps=gaps, cuts=cuts, baud=st.sampled_from([115_200, 1_000_000]))
def test_stream_is_intact_in_order_and_exactly_timed(
    writes: list[bytes], gaps: list[float], cuts: list[int], baud: int
) -> None:
    byte_time = 10 / baud

    async def main() -> tuple[list[float], list[tuple[float, bytes]]]:
        link = await MemoryLink("prop", baud).open()
        link.to_device.set_manipulator(split_at(*cuts))
        loop = asyncio.get_running_loop()
        total = sum(len(w) for w in writes)
        write_times = []

        async def writer() -> None:
            for data, gap in zip(writes, gaps, strict=False):
                await asyncio.sleep(gap)
                write_times.append(loop.time())
                link.host.write(data)

        task = loop.create_task(writer())
        got: list[tuple[float, bytes]] = []
        n = 0
        while n < total:
            chunk = await link.device.read()
            got.append((loop.time(), chunk))
            n += len(chunk)
        await task
        await link.close()
        return write_times, got

    write_times, got = run_virtual(main())
    assert b"".join(c for _, c in got) == b"".join(writes)
    times = [t for t, _ in got]
    assert times == sorted(times)
    # The wire is busy from each write's start; a read wakes when its last byte lands, neither earlier nor later.
    earliest = []
    busy = float("-inf")
    for t, data in zip(write_times, writes, strict=False):
        start = max(t, busy)
        earliest += [start + (i + 1) * byte_time for i in range(len(data))]
        busy = start + len(data) * byte_time
    k = 0
    for t, chunk in got:
        k += len(chunk)
        assert abs(t - earliest[k - 1]) < 1e-12
