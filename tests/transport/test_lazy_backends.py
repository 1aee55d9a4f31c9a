"""The transport package loads a backend only when one of its names is first used: no pyserial for a runtime on
memory or network links."""

from __future__ import annotations

import subprocess
import sys

import aet_rt.transport as transport


def _modules_after(code: str) -> set[str]:
    """The modules a fresh interpreter has loaded after running ``code``."""
    probe = f"import sys\n{code}\nprint('\\n'.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    return set(out.split())


def test_importing_the_package_loads_no_backend() -> None:
    loaded = _modules_after("import aet_rt.transport")
    assert not {"serial", "serial_asyncio"} & loaded
    assert not {f"aet_rt.transport.{m}" for m in ("serial_link", "pty", "net", "memory", "memory_wire")} & loaded


def test_a_backend_name_loads_its_module_only() -> None:
    loaded = _modules_after("from aet_rt.transport import MemoryLink, UdpLink")
    assert {"aet_rt.transport.memory", "aet_rt.transport.net"} <= loaded
    assert not {"serial", "serial_asyncio", "aet_rt.transport.serial_link"} & loaded


def test_every_exported_name_resolves() -> None:
    for name in transport.__all__:
        assert getattr(transport, name) is not None, name
    try:
        transport.NoSuchLink  # type: ignore[attr-defined]  # noqa: B018
    except AttributeError as exc:
        assert "NoSuchLink" in str(exc)
    else:
        raise AssertionError("an unknown name resolved")
