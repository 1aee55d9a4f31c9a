"""``aet-hil``: the vehicle's device emulators served in real time, for ``aet-run`` or a vendor tool to connect to.

    aet-hil --config configs/hil.yaml [--seed N] [--duration S] [--control-socket PATH]
            [--control-port P --token-file FILE] [--bench]
            [--rt-priority N] [--cpus LIST]

Prints one line per served device (``servo_bus pty=/dev/pts/N link={hil_dir}/servo_bus baud=…``,
``flight_board udp=HOST:PORT to=HOST:PORT``, …), the control port (``control unix=PATH [tcp=127.0.0.1:P]``), then
``ready``; afterwards a ``status`` line about once a second and, at exit, ``exit {json}`` with its own CPU use
(``resource.getrusage``: ``cpu_user_s``/``cpu_system_s`` since start; ``cpu_serving_s`` and ``cpu_fraction`` =
serving CPU / wall time, from ``ready`` to the stop). SIGINT/SIGTERM or the end of ``--duration`` stop it
cleanly (exit 0, symlinks removed). Fault commands: JSON lines on the control socket (``docs/operator.md``: the
same rules as aet-run's operator interface), or typed on its terminal.
Exit 2: the config is invalid; exit 1: an endpoint could not be served (another aet-hil holds its path: see
:mod:`~aet_rt.hil.lock`; its directory is not private: :func:`~aet_rt.transport.paths.ensure_private_dir`) or an
emulator failed. The flight board serves ``hil.serve.flight_board`` (the
companion) and, if set, ``hil.serve.gcs`` (a ground station), routed as an autopilot routes its links.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import resource
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from aet_rt.access import AccessError
from aet_rt.access.ports import with_overrides
from aet_rt.config import load_config
from aet_rt.config.access import PortAccessConfig
from aet_rt.config.errors import ConfigError
from aet_rt.config.model import AetConfig
from aet_rt.hil.control import ControlServer, TerminalControl
from aet_rt.hil.faults import FaultController
from aet_rt.hil.serve import HilRig, serve_echo, start_rig
from aet_rt.runtime import request_realtime
from aet_rt.runtime.clock import RealClock, unix_time_of
from aet_rt.sim.world import World
from aet_rt.transport import TransportError, parse_spec


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="aet-hil", description="Serve the AET device emulators in real time.")
    p.add_argument("--config", required=True, type=Path, help="a config with devices: and hil: (configs/hil.yaml)")
    p.add_argument("--seed", type=int, default=None, help="world seed (default: the config's sim.seed, else hil.seed)")
    p.add_argument("--duration", type=_positive_s, default=None, metavar="S",
                   help="stop after S seconds (default: until SIGINT/SIGTERM)")
    p.add_argument("--control-socket", type=Path, default=None, metavar="PATH",
                   help="the fault control's Unix socket (default: hil.control.socket, auto = "
                        "$XDG_RUNTIME_DIR/aet-hil/control.sock; printed as 'control unix=PATH')")
    p.add_argument("--control-port", type=_port, default=None, metavar="PORT",
                   help="the fault control on tcp://127.0.0.1:PORT too (0: any free port); needs --token-file")
    p.add_argument("--faults-port", type=_port, default=None, metavar="PORT", help=argparse.SUPPRESS)
    p.add_argument("--token-file", type=Path, default=None, metavar="FILE",
                   help="the TCP port's token: one line of >= 16 bytes in a file of mode 0600")
    p.add_argument("--bench", action="store_true", help="airframe held on a stand: only the arm moves (cheaper)")
    p.add_argument("--rt-priority", type=int, default=None, metavar="N",
                   help="SCHED_FIFO priority (below aet-run's 50, so the runtime still wins; default: none)")
    p.add_argument("--cpus", type=_cpu_list, default=None, metavar="LIST",
                   help="CPU affinity, e.g. 1 or 0,1 (aet-run on another core keeps both real-time)")
    p.add_argument("--status-interval", type=float, default=1.0, metavar="S",
                   help="seconds between status lines (default 1; 0: none)")
    return p


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: not a port number") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{port}: a TCP port is 0..65535 (0: any free)")
    return port


def _positive_s(text: str) -> float:
    try:
        seconds = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: not a number of seconds") from None
    if not seconds > 0.0:
        raise argparse.ArgumentTypeError(f"{text}: must be positive")
    return seconds


def _cpu_list(text: str) -> list[int]:
    try:
        cpus = [int(c) for c in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: CPU numbers separated by commas, e.g. 1 or 0,1") from None
    if any(c < 0 for c in cpus):
        raise argparse.ArgumentTypeError(f"{text!r}: CPU numbers are >= 0")
    return cpus


def _echo_mismatch(cfg: AetConfig) -> str | None:
    """The config layer matches endpoints without link options; an echo the runtime does not expect (or the
    reverse) would still break the servo bus, so say so."""
    assert cfg.devices is not None
    served, opened = serve_echo(cfg), parse_spec(cfg.devices.servo_bus.link).option("half_duplex")
    if served == opened:
        return None
    return (
        f"hil.serve.servo_bus {'echoes' if served else 'does not echo'} the host's bytes but "
        f"devices.servo_bus.link {'expects' if opened else 'does not expect'} one"
        " (put ?half_duplex=1 on both links, or on neither)"
    )


def _say(text: str) -> None:
    print(text, flush=True)


def _note(text: str) -> None:
    print(f"aet-hil: {text}", file=sys.stderr, flush=True)


def _control_access(cfg: AetConfig, args: argparse.Namespace) -> PortAccessConfig:
    """``hil.control`` with the command line's overrides (ValueError: a combination that cannot be served)."""
    assert cfg.hil is not None
    port = args.control_port
    if args.faults_port is not None:
        print("aet-hil: --faults-port is deprecated: use --control-port (with --token-file)", file=sys.stderr)
        port = args.faults_port if port is None else port
    return with_overrides(cfg.hil.control, socket=args.control_socket, port=port, token_file=args.token_file,
                          port_flag="--control-port")


class Status:
    """The once-a-second line: sim time, physics steps per second, skipped steps, bytes per link (to/from host)."""

    def __init__(self, rig: HilRig) -> None:
        self.rig = rig
        self._last = (rig.clock.now(), rig.world.steps)

    def line(self) -> str:
        now, world = self.rig.clock.now(), self.rig.world
        t0, steps0 = self._last
        self._last = (now, world.steps)
        rate = (world.steps - steps0) / max(now - t0, 1e-9)
        links = " ".join(f"{n}={w.wire.to_host_bytes}/{w.wire.from_host_bytes}" for n, w in self.rig.wires.items())
        return (
            f"status sim={world.time_s:.2f}s steps/s={rate:.0f} skipped={world.skipped_steps} "
            f"{links}"
        )


def _cpu_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return float(ru.ru_utime + ru.ru_stime)


def _usage(rig: HilRig, wall_s: float, cpu_at_ready_s: float, control: ControlServer) -> dict[str, Any]:
    """Own CPU use: totals since start (imports included) and the serving part (from ``ready`` to the stop)."""
    ru = resource.getrusage(resource.RUSAGE_SELF)
    serving = ru.ru_utime + ru.ru_stime - cpu_at_ready_s
    return {
        "wall_s": round(wall_s, 3),
        "cpu_user_s": round(ru.ru_utime, 3),
        "cpu_system_s": round(ru.ru_stime, 3),
        "cpu_serving_s": round(serving, 3),
        "cpu_fraction": round(serving / wall_s, 4) if wall_s > 0 else None,
        "max_rss_kib": ru.ru_maxrss,
        "sim_time_s": round(rig.world.time_s, 3),
        "world_steps": rig.world.steps,
        "skipped_steps": rig.world.skipped_steps,
        "control_commands": control.commands,
        "control_refused": control.refused,
        "links": {n: w.wire.as_dict() for n, w in rig.wires.items()},
    }


async def _wait(stop: asyncio.Event, rig: HilRig, args: argparse.Namespace, status: Status) -> BaseException | None:
    clock = rig.clock
    start = clock.now()
    interval = args.status_interval if args.status_interval > 0 else 0.25
    k = 0
    while not stop.is_set():
        k += 1
        deadline = start + k * interval
        if args.duration is not None:
            deadline = min(deadline, start + args.duration)
        try:
            async with clock.timeout(max(deadline - clock.now(), 0.0)):
                await stop.wait()
        except TimeoutError:
            pass
        failure = rig.failed()
        if failure is not None:
            return failure
        if args.status_interval > 0 and not stop.is_set():
            _say(status.line())
        if args.duration is not None and clock.now() - start >= args.duration:
            break
    return None


async def _serve(cfg: AetConfig, args: argparse.Namespace) -> int:
    assert cfg.hil is not None
    clock = RealClock()
    world = World(cfg, seed=args.seed)
    world.bench = args.bench
    rig = await start_rig(cfg, world, clock, unix_time=unix_time_of(clock))
    controller = FaultController(rig)
    control: ControlServer | None = None
    terminal: TerminalControl | None = None
    try:
        controller.apply_config(cfg.hil.faults)
        control = await ControlServer(controller, args.control, clock, _note).open()
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        _say(f"aet-hil config={args.config} seed={world.seed} physics_hz={1.0 / world.dt:g}")
        for note in rig.notes:
            print(f"aet-hil: {note}", file=sys.stderr)
        for endpoint in rig.endpoints:
            _say(endpoint.line())
        _say("control " + " ".join(control.endpoints()))
        if sys.stdin is not None and sys.stdin.isatty():
            try:
                terminal = TerminalControl(controller, sys.stdin.fileno(), _say).open()
                _say("control tty: type JSON commands, e.g. {\"fault\": \"imu_unplug\", \"disk\": 2}")
            except AccessError as exc:
                _note(str(exc))
        _say("ready")
        start, cpu_at_ready = clock.now(), _cpu_s()
        failure = await _wait(stop, rig, args, Status(rig))
        wall = clock.now() - start
    finally:
        if terminal is not None:
            terminal.close()
        if control is not None:
            await control.close()
        await rig.stop()
    if failure is not None:
        print(f"aet-hil: an emulator failed: {failure!r}", file=sys.stderr)
    _say("exit " + json.dumps(_usage(rig, wall, cpu_at_ready, control)))
    return 1 if failure is not None else 0


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        cfg = load_config(args.config)
    except ConfigError as exc:
        print(f"aet-hil: {exc}", file=sys.stderr)
        return 2
    if cfg.hil is None or cfg.devices is None:
        print(f"aet-hil: {args.config}: needs devices: and hil: sections", file=sys.stderr)
        return 2
    try:
        args.control = _control_access(cfg, args)
    except ValueError as exc:
        print(f"aet-hil: {exc}", file=sys.stderr)
        return 2
    warning = _echo_mismatch(cfg)
    if warning:
        print(f"aet-hil: warning: {warning}", file=sys.stderr)
    if args.rt_priority is not None or args.cpus is not None:
        report = request_realtime(args.rt_priority, lock_memory=False, cpus=args.cpus, cpu_latency_us=None)
        for line in report.lines():
            print(f"aet-hil realtime: {line}", file=sys.stderr)
    try:
        return asyncio.run(_serve(cfg, args))
    except KeyboardInterrupt:  # before the signal handlers were installed: the rig was stopped on the way out
        return 0
    except (TransportError, OSError, ValueError, AccessError) as exc:
        print(f"aet-hil: cannot serve: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
