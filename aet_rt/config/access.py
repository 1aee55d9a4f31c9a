"""Who may reach a local command port, and how much: the ``operator:`` section of aet-run and ``hil.control``
of aet-hil (``docs/operator.md``; the rules are in :mod:`aet_rt.access.lines`)."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator

from aet_rt.config.base import ConfigModel

AUTO = "auto"


class TcpAccessConfig(ConfigModel):
    """A loopback TCP port, for clients that cannot open a Unix socket; every connection must send the token."""

    host: Literal["127.0.0.1", "::1"] = Field(
        default="127.0.0.1", description="loopback only: the token travels in clear (tunnel the socket with ssh)")
    port: int = Field(ge=0, le=65535, description="0: any free port (printed at start)")
    token_file: Path = Field(description="a file of mode 0600 (or 0400) holding one line of at least 16 bytes")
    auth_timeout_s: float = Field(default=5.0, gt=0.0, le=60.0, description="the token line must come this soon")


class PortAccessConfig(ConfigModel):
    socket: str | None = Field(
        default=AUTO, description="auto: <runtime dir>/<app>/<name>.sock; a path (its directory must be private); "
                                  "null: no Unix socket")
    tcp: TcpAccessConfig | None = None
    max_clients: int = Field(default=4, ge=1, le=64)
    idle_timeout_s: float = Field(default=60.0, gt=0.0, le=86400.0, description="no command line this long: closed")
    max_line_bytes: int = Field(default=16384, ge=256, le=65536, description="the parse cost grows with it")
    max_lines_per_s: float = Field(default=50.0, gt=0.0, le=1000.0, description="per connection; faster ones wait")
    reply_timeout_s: float = Field(default=5.0, gt=0.0, le=600.0, description="a reply not read this long: dropped")

    @model_validator(mode="after")
    def _somewhere(self) -> PortAccessConfig:
        if self.socket is None and self.tcp is None:
            raise ValueError("socket and tcp are both null: the port would serve nowhere")
        if self.socket is not None and self.socket != AUTO and not self.socket.endswith(".sock"):
            raise ValueError(f"socket: {self.socket!r}: name the socket file (…/name.sock), or auto")
        return self
