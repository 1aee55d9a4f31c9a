"""Benchmark: aet-hil's reply latency and IMU stream regularity, idle and under CPU load. Prints ONE JSON object.

For each scenario an ``aet-hil`` subprocess serves a copy of configs/hil.yaml (ptys in a temporary directory, free
UDP ports). A client thread plays the runtime's servo loop: a READ of present position/speed/load (id 1, 6 bytes
from register 56) every 2 ms (500 Hz) on the servo-bus pty, timing host write → first reply byte (select on the
pty) and → whole reply. Another thread reads the IMU 1 pty and stamps each acceleration frame (0x55 0x51) as it
arrives: the stream period (nominal 5 ms) and the gaps a runtime would see as a stale IMU (> 20 ms: 4 periods).

Scenarios: ``idle``; ``load`` (``--load`` background ``python -c 'while 1: pass'`` processes, one per core by
default); ``load_rt_hil`` (the same, aet-hil started with ``--rt-priority 40 --cpus 1``; whether the kernel granted it
is reported from aet-hil's own ``realtime:`` lines); ``load_rt_both`` (the client too, as aet-run would be:
SCHED_FIFO 50 on CPU 0). ``pty_floor``: the same loads with no aet-hil, a bare echo thread on a pty master (8-byte
write → echo), plain and both sides SCHED_FIFO: the kernel's own pty delivery (its flip-buffer work runs in a
normal-priority kworker), below which no emulator can answer. Numbers are wall-clock and depend on the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import select
import subprocess
import sys
import tempfile
import termios
import threading
import time
import tty
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]
sys.path.insert(0, str(ROOT))

import numpy as np

from tests.hil.process import HilProcess, free_port

SERVO_PERIOD_S = 0.002
IMU_PERIOD_S = 0.005
STALE_S = 0.020
REPLY_LEN = 6 + 6  # FF FF id len err + 6 data + checksum
BUSY = "while 1: pass"


def read_request(servo_id: int = 1, address: int = 56, count: int = 6) -> bytes:
    body = [servo_id, 4, 0x02, address, count]
    return bytes([0xFF, 0xFF, *body, ~sum(body) & 0xFF])


def config(directory: Path) -> Path:
    links = {n: f"pty:{directory / n}" for n in ("servo_bus", "imu1", "imu2", "imu3")}
    board, odometry, gcs = free_port(), free_port(), free_port()
    text = {
        "extends": str(ROOT / "configs" / "hil.yaml"),
        "devices": {
            "servo_bus": {"link": links["servo_bus"]},
            "imus": [{"disk": d, "link": links[f"imu{d}"], "baud": 230400, "output_rate_hz": 200} for d in (1, 2, 3)],
            "flight_board": {"link": f"udp:127.0.0.1:{board}"},
            "odometry": {"link": f"udp:127.0.0.1:{odometry}"},
        },
        "hil": {"serve": {
            "servo_bus": links["servo_bus"], "imus": {d: links[f"imu{d}"] for d in (1, 2, 3)},
            "flight_board": f"udpout:127.0.0.1:{board}", "odometry": f"udpout:127.0.0.1:{odometry}",
            "gcs": f"udpout:127.0.0.1:{gcs}",
        }},
    }  # fmt: skip
    path = directory / "hil-bench.yaml"
    path.write_text(json.dumps(text))
    return path


def _raw(path: str) -> int:
    fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    tty.setraw(fd)
    termios.tcflush(fd, termios.TCIOFLUSH)
    return fd


def _client_realtime(rt: bool) -> None:
    """This thread as aet-run would be: SCHED_FIFO 50 on CPU 0 (README: aet-hil on CPU 1 below it)."""
    if rt:
        os.sched_setaffinity(0, {0})
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))


def servo_client(path: str, seconds: float, out: dict[str, Any], rt: bool = False) -> None:
    _client_realtime(rt)
    fd = _raw(path)
    first, whole, missed = [], [], 0
    request = read_request()
    try:
        t_next = time.perf_counter()
        end = t_next + seconds
        while t_next < end:
            t0 = time.perf_counter()
            os.write(fd, request)
            got, t_first = b"", None
            deadline = t0 + 0.05  # the config's reply timeout margin
            while len(got) < REPLY_LEN:
                ready, _, _ = select.select([fd], [], [], max(deadline - time.perf_counter(), 0.0))
                if not ready:
                    break
                chunk = os.read(fd, 256)
                if t_first is None:
                    t_first = time.perf_counter()
                got += chunk
            if len(got) >= REPLY_LEN and t_first is not None:
                first.append(t_first - t0)
                whole.append(time.perf_counter() - t0)
            else:
                missed += 1
                time.sleep(0.01)
                termios.tcflush(fd, termios.TCIFLUSH)
            t_next += SERVO_PERIOD_S
            pause = t_next - time.perf_counter()
            if pause > 0:
                time.sleep(pause)
            else:
                t_next = time.perf_counter()
    finally:
        os.close(fd)
    out.update(requests=len(first) + missed, missed=missed, first_byte_us=_stats(first), reply_us=_stats(whole))


def imu_client(path: str, seconds: float, out: dict[str, Any], rt: bool = False) -> None:
    _client_realtime(rt)
    fd = _raw(path)
    stamps: list[float] = []
    tail = b""
    try:
        end = time.perf_counter() + seconds
        while time.perf_counter() < end:
            ready, _, _ = select.select([fd], [], [], 0.1)
            if not ready:
                continue
            now = time.perf_counter()
            data = tail + os.read(fd, 4096)
            stamps += [now] * data.count(b"\x55\x51")
            tail = data[-1:]
    finally:
        os.close(fd)
    periods = np.diff(stamps[1:])  # the first read may hold a backlog
    out.update(
        frames=len(stamps),
        period_ms=_stats(list(periods), scale=1e3),
        jitter_ms_p99=_jitter_ms(periods),
        stale_gaps=int(np.sum(periods > STALE_S)),
    )


def _jitter_ms(periods: Any) -> float | None:
    """p99 of |period − nominal|."""
    if len(periods) == 0:
        return None
    return round(float(np.percentile(np.abs(periods - IMU_PERIOD_S), 99)) * 1e3, 3)


def _stats(values: list[float], scale: float = 1e6) -> dict[str, float] | None:
    if not values:
        return None
    a = np.asarray(values) * scale
    return {k: round(float(v), 1) for k, v in
            (("p50", np.percentile(a, 50)), ("p99", np.percentile(a, 99)), ("max", a.max()))}  # fmt: skip


def scenario(name: str, load: int, hil_args: list[str], seconds: float, client_rt: bool) -> dict[str, Any]:
    busy = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(load)]
    try:
        with tempfile.TemporaryDirectory(prefix="aet-hil-bench-") as tmp:
            cfg = config(Path(tmp))
            with HilProcess(cfg, "--status-interval", "0", *hil_args, wait_s=30.0, cwd=ROOT) as hil:
                servo: dict[str, Any] = {}
                imu: dict[str, Any] = {}
                bus, imu1 = hil.endpoints["servo_bus"]["link"], hil.endpoints["imu1"]["link"]
                threads = [
                    threading.Thread(target=servo_client, args=(bus, seconds, servo, client_rt)),
                    threading.Thread(target=imu_client, args=(imu1, seconds, imu, client_rt)),
                ]
                for t in threads:
                    t.start()
                for t in threads:
                    t.join()
                hil.stop()
            realtime = [line for line in hil.stderr.splitlines() if "realtime:" in line]
            usage = hil.usage or {}
    finally:
        for p in busy:
            p.kill()
            p.wait()
    return {
        "name": name, "load_processes": load, "aet_hil_args": hil_args, "client_fifo50_cpu0": client_rt,
        "servo": servo, "imu1": imu,
        "aet_hil_cpu_fraction": usage.get("cpu_fraction"), "skipped_steps": usage.get("skipped_steps"),
        "realtime": realtime,
    }  # fmt: skip


def pty_floor(load: int, rt: bool, seconds: float) -> dict[str, Any]:
    """Round trip through a bare pty echo (see the module doc)."""
    busy = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(load)]
    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)

    def echo() -> None:
        if rt:
            os.sched_setaffinity(0, {1})
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(40))
        while (data := os.read(master, 64)) != b"q":
            os.write(master, data)

    thread = threading.Thread(target=echo)
    thread.start()
    rtt: list[float] = []
    out: dict[str, Any] = {}

    def client() -> None:
        _client_realtime(rt)
        end = time.perf_counter() + seconds
        while time.perf_counter() < end:
            t0 = time.perf_counter()
            os.write(slave, b"x" * 8)
            if select.select([slave], [], [], 1.0)[0]:
                os.read(slave, 64)
                rtt.append(time.perf_counter() - t0)
            time.sleep(SERVO_PERIOD_S)
        out["round_trip_us"] = _stats(rtt)

    try:
        runner = threading.Thread(target=client)
        runner.start()
        runner.join()
    finally:
        os.write(slave, b"q")
        thread.join()
        os.close(master)
        os.close(slave)
        for p in busy:
            p.kill()
            p.wait()
    return {"name": f"pty_floor{'_rt' if rt else ''}", "load_processes": load, **out}


# name: (background load, aet-hil --rt-priority 40 --cpus 1, client SCHED_FIFO 50 on CPU 0)
PLAN = {
    "idle": (False, False, False),
    "load": (True, False, False),
    "load_rt_hil": (True, True, False),
    "load_rt_both": (True, True, True),
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=6.0, help="measurement per scenario")
    p.add_argument("--load", type=int, default=os.cpu_count() or 2, help="busy-loop processes under load")
    p.add_argument("--only", choices=[*PLAN, "pty_floor"], action="append", help="run just these")
    args = p.parse_args()
    chosen = args.only or [*PLAN, "pty_floor"]
    results = []
    for name in chosen:
        if name == "pty_floor":
            results += [pty_floor(args.load, rt, args.seconds) for rt in (False, True)]
            continue
        loaded, rt_hil, rt_client = PLAN[name]
        hil_args = ["--rt-priority", "40", "--cpus", "1"] if rt_hil else []
        results.append(scenario(name, args.load if loaded else 0, hil_args, args.seconds, rt_client))
    print(json.dumps({
        "bench": "hil", "cpus": os.cpu_count(), "seconds": args.seconds,
        "servo_request_period_ms": SERVO_PERIOD_S * 1e3, "imu_period_ms": IMU_PERIOD_S * 1e3,
        "scenarios": results,
    }))  # fmt: skip


if __name__ == "__main__":
    main()
