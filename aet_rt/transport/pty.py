"""Pseudo-terminal pairs: an emulator serves the master end, a driver or a vendor SDK opens the slave path.

The pair keeps its own descriptor on the slave side open for its whole life, so a client may open and close the
path as often as it likes without the master seeing EIO. The slave is put in raw mode (no echo, no line editing,
no CR/LF translation); a client that opens it with pyserial reconfigures it anyway.
"""

from __future__ import annotations

import asyncio
import errno
import os
import tty

from aet_rt.transport.base import LinkInfo, LinkKind
from aet_rt.transport.errors import OpenFailed
from aet_rt.transport.link import LinkBase, describe_os_error
from aet_rt.transport.serial_link import SerialLink
from aet_rt.transport.spec import LinkSpec

_READ_CHUNK = 4096


class PtyMaster(LinkBase):
    """The master end of a pty as a byte stream (non-blocking fd on the running loop)."""

    def __init__(self, info: LinkInfo) -> None:
        super().__init__(info)
        self._master: int | None = None
        self._slave: int | None = None
        self._slave_path = ""
        self._out = bytearray()
        self._loop: asyncio.AbstractEventLoop | None = None

    @property
    def slave_path(self) -> str:
        """The /dev/pts/N path a client opens (empty until opened)."""
        return self._slave_path

    async def _open_impl(self) -> None:
        try:
            master, slave = os.openpty()
        except OSError as exc:
            raise OpenFailed("pty", *describe_os_error(exc)) from exc
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self._slave_path = os.ttyname(slave)
        self._loop = asyncio.get_running_loop()
        self._loop.add_reader(master, self._on_readable)
        self._rename(f"pty-master:{self._slave_path}")

    def _on_readable(self) -> None:
        assert self._master is not None
        try:
            data = os.read(self._master, _READ_CHUNK)
        except BlockingIOError:
            return
        except OSError as exc:
            # EIO: no slave descriptor left open — cannot happen while we hold ours, so treat it as fatal.
            self._stop_reading()
            self._lost(f"pty read failed: {exc}")
            return
        if data:
            self._rx.feed(data)

    def _send(self, data: bytes) -> None:
        if self._out:
            self._out += data
            return
        written = self._write_some(data)
        if written < len(data):
            self._out += data[written:]
            assert self._loop is not None and self._master is not None
            self._loop.add_writer(self._master, self._on_writable)
            self._pause_writing()

    def _write_some(self, data: bytes | bytearray) -> int:
        assert self._master is not None
        try:
            return os.write(self._master, data)
        except BlockingIOError:
            return 0
        except OSError as exc:
            if exc.errno == errno.EINTR:
                return 0
            self._lost(f"pty write failed: {exc}")
            return len(data)

    def _on_writable(self) -> None:
        written = self._write_some(self._out)
        del self._out[:written]
        if not self._out:
            assert self._loop is not None and self._master is not None
            self._loop.remove_writer(self._master)
            self._resume_writing()

    def _stop_reading(self) -> None:
        if self._loop is not None and self._master is not None and not self._loop.is_closed():
            self._loop.remove_reader(self._master)
            self._loop.remove_writer(self._master)

    def _abort_impl(self) -> None:
        self._stop_reading()
        for fd in (self._master, self._slave):
            if fd is not None:
                os.close(fd)
        self._master = self._slave = None
        self._out.clear()


class PtyLink(SerialLink):
    """A client on an existing pty path (``pty:PATH@BAUD``): a :class:`SerialLink` without adapter tuning, that
    opens only a pty of ours (:func:`~aet_rt.transport.paths.check_device_path`)."""

    def __init__(self, path: str, baud: int = 115200, *, half_duplex: bool = False) -> None:
        super().__init__(path, baud, half_duplex=half_duplex, low_latency=False, name=f"pty:{path}@{baud}",
                         require_pty=True)


class PtyPair:
    """A pty pair: ``master`` is a :class:`ByteStream` for an emulator, ``slave_path`` is for the client.

    ``baud`` is only a declared rate (a pty moves bytes instantly); it is what :attr:`LinkInfo.baud` reports so
    drivers and budget checks see the rate of the wire being emulated.
    """

    def __init__(self, baud: int | None = None, *, half_duplex: bool = False) -> None:
        self.master = PtyMaster(LinkInfo("pty-master", LinkKind.PTY, baud=baud, half_duplex=half_duplex))
        self._baud = baud
        self._half_duplex = half_duplex

    @property
    def slave_path(self) -> str:
        return self.master.slave_path

    async def open(self) -> PtyPair:
        await self.master.open()
        return self

    def client(self) -> PtyLink:
        """A link on the slave path (what a driver gets from ``open_link("pty:PATH@BAUD")``)."""
        return PtyLink(self.slave_path, self._baud or 115200, half_duplex=self._half_duplex)

    async def close(self) -> None:
        await self.master.close()

    async def __aenter__(self) -> PtyPair:
        return await self.open()

    async def __aexit__(self, *exc: object) -> None:
        await self.close()


def pty_from_spec(spec: LinkSpec) -> PtyLink:
    """Backend factory for ``pty:PATH[@BAUD]`` specs."""
    return PtyLink(spec.path, spec.baud if spec.baud is not None else 115200, half_duplex=spec.option("half_duplex"))
