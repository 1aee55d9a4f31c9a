"""The built-in simulated vehicle for ``aet-run``: the World physics and every device emulator, in-process,
behind memory links, so the daemon talks to it only through real bytes (ArduPilot SITL style)."""

from __future__ import annotations

import importlib
from collections.abc import Awaitable, Callable
from typing import Any

from aet_rt.config import AetConfig
from aet_rt.sim.backend import build_sim
from aet_rt.sim.world import World


async def start_simulated_vehicle(cfg: AetConfig, *, seed: int | None = None,
                                  real_time: bool = False) -> tuple[World, Callable[[], Awaitable[None]]]:
    """Start the World and the emulators on the running loop; returns the World and an async stop function."""
    world = World(cfg, seed=seed)
    # In real time, wake the physics at 500 Hz and step it in catch-up batches: waking at 2 kHz on a shared
    # 2-core machine costs more than the physics itself.
    handle = await build_sim(cfg, world, physics_wake_hz=500.0 if real_time else None)
    stops: list[Callable[[], Awaitable[None]]] = [handle.stop]
    board = _optional_flight_board(cfg, world)
    if board is not None:
        stops.insert(0, await board)

    async def stop() -> None:
        for fn in stops:
            await fn()

    return world, stop


def _optional_flight_board(cfg: AetConfig, world: World) -> Awaitable[Callable[[], Awaitable[None]]] | None:
    """The MAVLink autopilot + odometry emulators, when this build has them."""
    try:
        module: Any = importlib.import_module("aet_rt.sim.flight_board_sim")
    except ModuleNotFoundError:
        return None
    start: Callable[[AetConfig, World], Awaitable[Callable[[], Awaitable[None]]]] = module.start_flight_board
    return start(cfg, world)
