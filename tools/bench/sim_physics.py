"""Benchmark of the simulation side: the World's physics and the emulators on the virtual loop. Prints one JSON object.

* ``quad_step_us``: one airframe step (:meth:`Quadrotor.step`, in the air, with the arm's load);
* ``world_step_airframe_us``: one :meth:`World.step` that is not an arm step (wind + airframe);
* ``world_arm_step_us``: one arm step (arm physics, six servo motors, COM load, end-disk poses; the IMU truth's
  rates and specific forces are derived when an emulator reads them, which the loop runs below include);
* ``world_step_us``: the mean World step at the configured rates (airframe at ``physics_hz``, arm at ``arm_hz``)
  and ``world_cpu_ms_per_sim_s``, the physics' CPU per simulated second;
* ``emulators_cpu_ms_per_sim_s``: the emulators on the virtual loop without the physics task (3 streaming IMUs
  at their configured rate, the servo bus answering a 500 Hz SYNC_WRITE of goal speeds + SYNC_READ of 8 bytes
  from 6 servos, pre-encoded bytes written by a minimal host that drains every link without parsing), memory
  links and the loop included;
* ``sim_cpu_ms_per_sim_s``: the same with the physics task (``build_sim`` as the runtime uses it), and
  ``sim_s_per_cpu_s``, its inverse: how many simulated seconds one CPU second buys.

CPU time is ``time.process_time`` (the machine may be loaded; wall time beside it). ``--profile`` prints the
cProfile of the full run to stderr.
"""

from __future__ import annotations

import argparse
import asyncio
import cProfile
import json
import pstats
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
# tools/bench/protocols.py would shadow the protocols package (the script's directory comes first on sys.path)
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]
sys.path.insert(0, str(HERE.parents[1]))

from aet_rt.config import AetConfig, load_config  # noqa: E402
from aet_rt.runtime import run_virtual  # noqa: E402
from aet_rt.sim.backend import build_sim  # noqa: E402
from aet_rt.sim.world import World  # noqa: E402
from aet_rt.transport import open_link  # noqa: E402
from aet_rt.transport.errors import LinkClosed  # noqa: E402
from protocols.sts import sync_read, sync_write  # noqa: E402

CONFIG = HERE.parents[1] / "configs" / "sim.yaml"
SIM_SECONDS = 10.0
BUS_HZ = 500.0


def _best_us(fn: Any, n: int, repeats: int = 5) -> float:
    """Best-of-``repeats`` mean CPU µs per call of ``fn`` (CPU time and the minimum: the machine may be loaded)."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.process_time()
        for _ in range(n):
            fn()
        best = min(best, (time.process_time() - t0) / n)
    return best * 1e6


def _world(cfg: AetConfig) -> World:
    world = World(cfg)
    world.start_hovering(3.0)
    for servo_id in world.motors:
        world.motors[servo_id].regs.goal_position = 2048 + 300 * servo_id  # the arm bends: the arm step is real
    world.advance(0.5)
    return world


def _physics(cfg: AetConfig) -> dict[str, float]:
    world = _world(cfg)
    quad, load = world.quad, world.arm_load
    cmd = world.rotor_commands.copy()
    dt = world.dt
    out = {"quad_step_us": _best_us(lambda: quad.step(dt, cmd, load), 2000)}
    world = _world(cfg)
    world.arm_divider = 10**9  # never an arm step
    out["world_step_airframe_us"] = _best_us(world.step, 2000)
    world = _world(cfg)
    out["world_arm_step_us"] = _best_us(world._arm_step, 500)
    world = _world(cfg)
    steps = round(1.0 / world.dt)
    per_step = _best_us(world.step, steps, repeats=3)
    out["world_step_us"] = per_step
    out["world_cpu_ms_per_sim_s"] = per_step * steps / 1000.0
    out["physics_hz"] = 1.0 / world.dt
    out["arm_hz"] = 1.0 / world.arm_dt
    return out


async def _drain(link: Any) -> None:
    while True:
        try:
            await link.read(65536)
        except LinkClosed:
            return


def _speed(k: int) -> int:
    """Goal speed of cycle ``k`` (steps/s, sign-magnitude bit 15): a slow sine, ±200 steps/s."""
    v = round(200 * np.sin(k / 100.0))
    return (1 << 15) | -v if v < 0 else v


async def _host_and_sim(cfg: AetConfig, run_physics: bool, seconds: float) -> World:
    assert cfg.devices is not None
    world = _world(cfg)
    sim = await build_sim(cfg, world, run_physics=run_physics)
    links = [await open_link(cfg.devices.servo_bus.transport_link)]
    links += [await open_link(imu.transport_link) for imu in cfg.devices.imus]
    drains = [asyncio.create_task(_drain(link)) for link in links]
    ids = [s.id for s in cfg.devices.servo_bus.servos]
    read = sync_read(56, 8, ids)
    # the host's requests are encoded beforehand: the run measures the emulators, not the host's encoder
    cycles = [sync_write(46, 2, {i: _speed(k).to_bytes(2, "little") for i in ids}) + read for k in range(628)]
    loop = asyncio.get_running_loop()
    start = loop.time()
    try:
        for k in range(round(seconds * BUS_HZ)):
            links[0].write(cycles[k % len(cycles)])
            await asyncio.sleep(max(0.0, start + (k + 1) / BUS_HZ - loop.time()))
    finally:
        for task in drains:
            task.cancel()
        await asyncio.gather(*drains, return_exceptions=True)
        for link in links:
            await link.close()
        await sim.stop()
    return world


def _run_cpu(cfg: AetConfig, run_physics: bool, seconds: float, profile: bool = False) -> dict[str, float]:
    profiler = cProfile.Profile() if profile else None
    c0, w0 = time.process_time(), time.perf_counter()
    if profiler is not None:
        profiler.enable()
    world = run_virtual(_host_and_sim(cfg, run_physics, seconds))
    if profiler is not None:
        profiler.disable()
        pstats.Stats(profiler, stream=sys.stderr).sort_stats("tottime").print_stats(40)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    return {"cpu_ms_per_sim_s": cpu / seconds * 1000.0, "wall_ms_per_sim_s": wall / seconds * 1000.0,
            "world_steps": float(world.steps)}  # fmt: skip


def _cpu(run: dict[str, float]) -> float:
    return run["cpu_ms_per_sim_s"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=SIM_SECONDS, help="simulated seconds of each loop run")
    parser.add_argument("--profile", action="store_true", help="cProfile of the full run to stderr")
    parser.add_argument("--repeats", type=int, default=3, help="runs of each loop measurement (the best counts)")
    args = parser.parse_args()
    cfg = load_config(CONFIG)
    out: dict[str, Any] = {"config": CONFIG.name, "sim_seconds": args.seconds}
    out.update(_physics(cfg))
    # best of --repeats runs each: CPU time still grows when the other core's load evicts our caches
    emulators = min((_run_cpu(cfg, False, args.seconds) for _ in range(args.repeats)), key=_cpu)
    full = min((_run_cpu(cfg, True, args.seconds, args.profile) for _ in range(args.repeats)), key=_cpu)
    out["emulators_cpu_ms_per_sim_s"] = emulators["cpu_ms_per_sim_s"]
    out["sim_cpu_ms_per_sim_s"] = full["cpu_ms_per_sim_s"]
    out["sim_wall_ms_per_sim_s"] = full["wall_ms_per_sim_s"]
    out["sim_s_per_cpu_s"] = 1000.0 / full["cpu_ms_per_sim_s"]
    out["world_steps_in_run"] = full["world_steps"]
    print(json.dumps({k: round(v, 3) if isinstance(v, float) else v for k, v in out.items()}))


if __name__ == "__main__":
    main()
