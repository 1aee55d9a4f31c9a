"""The flight recorder: where ``aet-run`` writes its MCAP file, and how the writer batches and ends chunks."""

from __future__ import annotations

import enum

from pydantic import Field

from aet_rt.config.base import ConfigModel


class RecordingCompression(enum.StrEnum):
    NONE = "none"
    LZ4 = "lz4"
    ZSTD = "zstd"


class RecordingConfig(ConfigModel):
    enabled: bool = Field(default=True, description="record every run (aet-run --no-record turns it off)")
    directory: str | None = Field(
        default=None, description="where the runs go (aet-run --record-dir overrides; none: "
                                  "$XDG_STATE_HOME/aet-rt/runs, else ~/.local/state/aet-rt/runs)")
    queue_messages: int = Field(default=200_000, ge=1024, le=10_000_000,
                                description="messages queued for the writer thread; more are dropped and counted")
    chunk_kib: int = Field(default=1024, ge=16, le=65536, description="largest chunk (uncompressed) before it ends")
    flush_period_s: float = Field(default=0.05, gt=0.0, le=10.0,
                                  description="a chunk ends and is handed to the OS at least this often: what a "
                                              "kill -9 loses")
    compression: RecordingCompression = RecordingCompression.LZ4
