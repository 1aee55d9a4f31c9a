"""The flight recorder, writer side: the batches the loop queued, encoded and written to MCAP by the writer thread.

The writer is the Foxglove SDK's (``foxglove.open_mcap``, Rust): ``tools/bench/record.py`` measured it at about a
third of the pure-Python ``mcap`` writer's CPU per message. Payloads are JSON by orjson (records are frozen
dataclasses holding numpy arrays, which it encodes directly); log lines and the UAV pose use Foxglove's well-known
``foxglove.Log`` and ``foxglove.PoseInFrame`` (protobuf, from the SDK). A chunk ends at ``chunk_kib`` or at each
:meth:`McapSink.sync` (every ``flush_period_s``), and goes to the OS then: a ``kill -9`` leaves complete chunks.

The file goes through :class:`_File`, so that the first OSError (ENOSPC, EIO) is the one reported, not the SDK's
generic RuntimeError around it.
"""

from __future__ import annotations

import base64
import contextlib
import io
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Any

import foxglove
import orjson
from foxglove.channels import LogChannel, PoseInFrameChannel
from foxglove.messages import Log, LogLevel, Pose, PoseInFrame, Quaternion, Timestamp, Vector3

from aet_rt.app.recording import Declare
from aet_rt.config.recording import RecordingCompression, RecordingConfig

_OPTIONS = orjson.OPT_SERIALIZE_NUMPY
_LEVELS = {"DEBUG": LogLevel.Debug, "INFO": LogLevel.Info, "WARNING": LogLevel.Warning, "ERROR": LogLevel.Error}
_COMPRESSION = {RecordingCompression.NONE: None, RecordingCompression.LZ4: foxglove.mcap.MCAPCompression.Lz4,
                RecordingCompression.ZSTD: foxglove.mcap.MCAPCompression.Zstd}
Log_ = Callable[[float, object], None]


def _default(value: Any) -> Any:
    """What orjson does not encode itself: mappings (device counters), numpy views it refuses, the rest as text."""
    if hasattr(value, "items"):
        return dict(value.items())
    if hasattr(value, "tolist"):
        return value.tolist()
    return str(value)


def _ns(t: float) -> int:
    return int(t * 1e9) if t > 0.0 else 0


class _File(io.RawIOBase):
    """The recording's file descriptor, counting bytes and keeping the first write error."""

    def __init__(self, path: Path, fail: Callable[[int], OSError | None] | None = None) -> None:
        super().__init__()
        self._f = open(path, "r+b", buffering=0)  # noqa: SIM115  (closed by close())
        self.bytes = 0
        self.error: OSError | None = None
        self._fail = fail  # tests: an OSError to raise instead of writing n bytes

    def writable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def write(self, data: Any) -> int:
        try:
            injected = None if self._fail is None else self._fail(len(data))
            if injected is not None:
                raise injected
            n = self._f.write(data)
        except OSError as exc:
            if self.error is None:
                self.error = exc
            raise
        self.bytes += n or 0
        return n or 0

    def seek(self, offset: int, whence: int = 0) -> int:
        return self._f.seek(offset, whence)

    def tell(self) -> int:
        return self._f.tell()

    def close(self) -> None:
        self._f.close()
        super().close()


class McapSink:
    """One MCAP file; ``write``, ``sync`` and ``close`` run on the recorder's writer thread only."""

    def __init__(self, path: Path, settings: RecordingConfig,
                 fail: Callable[[int], OSError | None] | None = None) -> None:
        self.path = path
        self._file = _File(path, fail)
        self._context = foxglove.Context()
        options = foxglove.mcap.MCAPWriteOptions(compression=_COMPRESSION[settings.compression],
                                                 chunk_size=settings.chunk_kib * 1024, profile="aet-rt",
                                                 compression_threads=0)
        self._writer = foxglove.open_mcap(self._file, context=self._context, writer_options=options)
        self._log: dict[int, Log_] = {}
        self._topics: dict[int, str] = {}
        self.counts: dict[str, int] = {}
        self._open = True

    def write(self, items: list[object]) -> int:
        for batch in items:
            assert isinstance(batch, list)
            log = self._log
            for item in batch:
                if type(item) is tuple:
                    channel, t, payload = item
                    log[channel](t, payload)
                elif isinstance(item, Declare):
                    self._declare(item)
        self._check()
        return len(items)

    def sync(self) -> None:
        self._call(self._writer.flush)

    def close(self) -> None:
        if self._open:
            self._open = False
            try:
                self._call(self._writer.close)
            finally:
                self._file.close()

    def abandon(self) -> None:
        """After a write error: let the file go as it is (no summary can be written)."""
        if self._open:
            self._open = False
            with contextlib.suppress(RuntimeError):
                self._writer.close()
            self._file.close()

    def totals(self) -> dict[str, Any]:
        return {"bytes": self._file.bytes, "messages": sum(self.counts.values()), "channels": len(self.counts),
                "per_channel": dict(self.counts)}

    def _call(self, fn: Callable[[], None]) -> None:
        try:
            fn()
        except RuntimeError:
            self._check()
            raise
        self._check()

    def _check(self) -> None:
        if self._file.error is not None:
            raise self._file.error

    # --- channels -------------------------------------------------------------------------------------------
    def _declare(self, d: Declare) -> None:
        self.counts[d.topic] = 0
        self._topics[d.index] = d.topic
        if d.kind == "log":
            self._log[d.index] = self._log_channel(d.topic)
            return
        schema = foxglove.Schema(name=d.schema_name or d.topic, encoding="jsonschema", data=orjson.dumps(d.schema))
        base = foxglove.Channel(d.topic, schema=schema, message_encoding="json", context=self._context,
                                metadata=dict(d.metadata)).base
        self._log[d.index] = self._json_channel(d.topic, d.kind, base.log)
        if d.topic == "/state/uav_estimate":
            self._log[d.index] = self._with_pose(self._log[d.index])

    def _json_channel(self, topic: str, kind: str, log: Callable[[bytes, int], None]) -> Log_:
        counts, dumps, b64 = self.counts, orjson.dumps, base64.b64encode

        if kind == "raw":
            def raw(t: float, payload: object) -> None:
                data, at = typing.cast(tuple[bytes, float | None], payload)
                log(dumps({"t": t, "at": at, "data": b64(data).decode()}), _ns(t if at is None else at))
                counts[topic] += 1
            return raw

        def encoded(t: float, payload: object) -> None:
            log(dumps(payload, default=_default, option=_OPTIONS), _ns(t))
            counts[topic] += 1
        return encoded

    def _log_channel(self, topic: str) -> Log_:
        channel, counts = LogChannel(topic, context=self._context), self.counts

        def line(t: float, payload: object) -> None:
            level, text = typing.cast(tuple[str, str], payload)
            ns = _ns(t)
            channel.log(Log(timestamp=Timestamp(ns // 10**9, ns % 10**9), level=_LEVELS.get(level, LogLevel.Info),
                            message=text, name="aet-run"), log_time=ns)
            counts[topic] += 1
        return line

    def _with_pose(self, state: Log_) -> Log_:
        """``/state/uav_estimate`` also as ``/uav/pose``: a foxglove.PoseInFrame the 3D panel shows."""
        topic = "/uav/pose"
        channel, counts = PoseInFrameChannel(topic, context=self._context), self.counts
        counts[topic] = 0

        def both(t: float, payload: object) -> None:
            state(t, payload)
            value = payload.value  # type: ignore[attr-defined]
            p, q = value.position_m.tolist(), value.quaternion.tolist()  # NED position, (w, x, y, z)
            ns = _ns(t)
            pose = Pose(position=Vector3(x=p[0], y=p[1], z=p[2]), orientation=Quaternion(x=q[1], y=q[2], z=q[3],
                                                                                           w=q[0]))
            channel.log(PoseInFrame(timestamp=Timestamp(ns // 10**9, ns % 10**9), frame_id="world_ned", pose=pose),
                        log_time=ns)
            counts[topic] += 1
        return both
