"""The built-in simulated vehicle for ``aet-run``: the World physics and every device emulator, in-process,
behind memory links, so the daemon talks to it only through real bytes (ArduPilot SITL style)."""

from __future__ import annotations

from dataclasses import dataclass

from aet_rt.config import AetConfig
from aet_rt.sim.backend import SimHandle, build_sim
from aet_rt.sim.flight_board.in_process import FlightBoardSim, start_flight_board
from aet_rt.sim.world import World


@dataclass
class SimulatedVehicle:
    """The running simulation: the physics, the device emulators (with their fault knobs) and the flight board."""

    world: World
    devices: SimHandle
    flight: FlightBoardSim

    async def stop(self) -> None:
        await self.flight.stop()
        await self.devices.stop()


async def start_simulated_vehicle(cfg: AetConfig, *, seed: int | None = None) -> SimulatedVehicle:
    """Start the World and every emulator on the running (virtual-time) loop."""
    world = World(cfg, seed=seed)
    devices = await build_sim(cfg, world)
    try:
        flight = await start_flight_board(cfg, world)
    except BaseException:
        await devices.stop()
        raise
    return SimulatedVehicle(world, devices, flight)
