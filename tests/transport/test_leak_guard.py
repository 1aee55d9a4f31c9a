"""The autouse resource guard must catch leaked tasks, threads and links, and pass clean tests."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CONFTEST = (ROOT / "tests" / "conftest.py").read_text(encoding="utf-8")

LEAKY = '''
import asyncio, threading
import pytest
import pytest_asyncio
from aet_rt.transport import MemoryLink

@pytest.mark.asyncio
async def test_leaks_task():
    asyncio.get_running_loop().create_task(asyncio.Event().wait(), name="forgotten")

@pytest.mark.asyncio
async def test_leaks_link():
    await MemoryLink("leaky").host.open()

def test_leaks_thread():
    stop = threading.Event()
    threading.Thread(target=stop.wait, name="stuck", daemon=True).start()
    test_leaks_thread.stop = stop

def test_leaks_task_on_own_loop():
    loop = asyncio.new_event_loop()
    loop.create_task(asyncio.Event().wait(), name="orphan")
    loop.run_until_complete(asyncio.sleep(0))
    loop.close()

@pytest.mark.asyncio
async def test_clean():
    link = await MemoryLink("clean").open()
    task = asyncio.get_running_loop().create_task(link.device.read())
    link.host.write(b"x")
    assert await task == b"x"
    await link.close()

@pytest_asyncio.fixture
async def serving():
    task = asyncio.get_running_loop().create_task(asyncio.Event().wait(), name="served")
    yield task
    task.cancel()

@pytest.mark.asyncio
async def test_fixture_task_cancelled_in_teardown_is_fine(serving):
    assert not serving.done()

def test_finally_release_thread():
    test_leaks_thread.stop.set()
'''


def test_guard_reports_each_leak_and_passes_clean_tests(
    pytester: pytest.Pytester, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A subprocess: in-process, the outer guard would see the inner session's deliberate leaks as its own.
    monkeypatch.setenv("PYTHONPATH", str(ROOT))
    pytester.makeconftest(CONFTEST)
    pytester.makepyfile(test_leaky=LEAKY)
    options = ("-p", "no:cacheprovider", "-o", "asyncio_mode=strict")
    options += ("-o", "asyncio_default_fixture_loop_scope=function")
    result = pytester.runpytest_subprocess(*options, timeout=60)
    outcomes = result.parseoutcomes()
    assert outcomes.get("passed") == 7, result.stdout.str()
    assert outcomes.get("errors") == 4, result.stdout.str()
    text = result.stdout.str()
    assert "forgotten" in text
    assert "orphan" in text
    assert "memory:leaky/host" in text
    assert "leaked threads: ['stuck']" in text
    assert "served" not in text
