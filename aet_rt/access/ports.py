"""A :class:`LineServer` as a :class:`PortAccessConfig` describes it: the socket's private directory made and
checked, the token read and checked, before anything listens."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from aet_rt.access.lines import CredentialsOf, Handler, LineLimits, LineServer, link_credentials
from aet_rt.access.paths import private_dir, read_secret, runtime_dir
from aet_rt.config.access import AUTO, PortAccessConfig, TcpAccessConfig
from aet_rt.runtime.clock import Clock


def socket_path(cfg: PortAccessConfig, app: str, name: str) -> Path | None:
    """Where the Unix socket goes (``auto``: ``<runtime dir>/<app>/<name>.sock``), its directory checked private."""
    if cfg.socket is None:
        return None
    path = runtime_dir(app) / f"{name}.sock" if cfg.socket == AUTO else Path(cfg.socket)
    private_dir(path.parent)
    return path


def limits_of(cfg: PortAccessConfig) -> LineLimits:
    return LineLimits(max_clients=cfg.max_clients, idle_timeout_s=cfg.idle_timeout_s,
                      max_line_bytes=cfg.max_line_bytes, max_lines_per_s=cfg.max_lines_per_s,
                      reply_timeout_s=cfg.reply_timeout_s,
                      auth_timeout_s=cfg.tcp.auth_timeout_s if cfg.tcp is not None else 5.0)


def configured_server(cfg: PortAccessConfig, app: str, name: str, handler: Handler, clock: Clock,
                      say: Callable[[str], None], *, credentials: CredentialsOf = link_credentials) -> LineServer:
    """The server, not yet open; :class:`~aet_rt.access.AccessError` if a directory or the token is refused."""
    server = LineServer(name, handler, limits_of(cfg), clock, say, credentials=credentials)
    path = socket_path(cfg, app, name)
    if path is not None:
        server.listen_unix(path)
    if cfg.tcp is not None:
        server.listen_tcp(cfg.tcp.host, cfg.tcp.port, read_secret(cfg.tcp.token_file))
    return server


def with_overrides(access: PortAccessConfig, *, socket: Path | None = None, port: int | None = None,
                   token_file: Path | None = None, port_flag: str = "--command-port") -> PortAccessConfig:
    """``access`` with a command line's overrides: another socket path; a TCP port, which needs a token file (from
    the flag or the config's ``tcp.token_file``). ValueError names a combination that cannot be served."""
    fields = access.model_dump()
    if socket is not None:
        fields["socket"] = str(socket)
    tcp = access.tcp
    if port is not None or token_file is not None:
        token = token_file or (tcp.token_file if tcp is not None else None)
        port = port if port is not None else (tcp.port if tcp is not None else None)
        if token is None:
            raise ValueError(f"{port_flag} needs --token-file FILE (a 0600 file holding the token): a TCP port can "
                             "be reached by every local user")
        if port is None:
            raise ValueError(f"--token-file without a TCP port ({port_flag} or the config's tcp: section)")
        base = tcp.model_dump() if tcp is not None else {}
        fields["tcp"] = TcpAccessConfig.model_validate({**base, "port": port, "token_file": token}).model_dump()
    return PortAccessConfig.model_validate(fields)
