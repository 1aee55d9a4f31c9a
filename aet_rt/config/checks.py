"""Cross-field rules a single section cannot see. Each returns located issues; all of them are reported at once."""

from __future__ import annotations

from collections import defaultdict
from typing import TYPE_CHECKING

from aet_rt.config.devices import DevicesConfig, ImuProtocol, MotorAxis, devices_of
from aet_rt.config.errors import ConfigIssue
from aet_rt.config.estimation import FILTERPY_EKF_BUDGET_US
from aet_rt.config.links import LinkScheme, parse_link
from aet_rt.config.loops import TASK_NAMES, LoopsConfig, exact_divider, nearest_rates
from aet_rt.config.wire import mavlink_message_names

if TYPE_CHECKING:
    from aet_rt.config.model import AetConfig
    from aet_rt.config.sim import FaultInjection


def _servo_issues(dev: DevicesConfig) -> list[ConfigIssue]:
    out: list[ConfigIssue] = []
    base = "devices.servo_bus.servos"
    seen_id: dict[int, int] = {}
    seen_name: dict[str, int] = {}
    per_section: dict[int, list[MotorAxis]] = defaultdict(list)
    for i, s in enumerate(dev.servo_bus.servos):
        if s.id in seen_id:
            out.append(ConfigIssue(f"{base}[{i}].id", f"duplicate servo id {s.id} (also {base}[{seen_id[s.id]}])"))
        seen_id.setdefault(s.id, i)
        if s.name in seen_name:
            out.append(ConfigIssue(f"{base}[{i}].name", f"duplicate servo name {s.name!r}"))
        seen_name.setdefault(s.name, i)
        if s.section > dev.arm_sections:
            out.append(
                ConfigIssue(f"{base}[{i}].section", f"section {s.section} > devices.arm_sections ({dev.arm_sections})")
            )
        per_section[s.section].append(s.axis)
    want = 2 * dev.arm_sections
    if len(dev.servo_bus.servos) != want:
        out.append(
            ConfigIssue(
                base,
                f"{len(dev.servo_bus.servos)} servos configured; the arm has "
                f"{dev.arm_sections} sections × 2 motor axes = {want}",
            )
        )
    for sec in range(1, dev.arm_sections + 1):
        axes = sorted(per_section.get(sec, []))
        if axes != [MotorAxis.P, MotorAxis.R]:
            got = ", ".join(a.value for a in axes) or "none"
            out.append(ConfigIssue(base, f"section {sec} needs one servo on axis r and one on axis p (has: {got})"))
    return out


def _imu_issues(dev: DevicesConfig) -> list[ConfigIssue]:
    out: list[ConfigIssue] = []
    base = "devices.imus"
    disks = [imu.disk for imu in dev.imus]
    for i, imu in enumerate(dev.imus):
        if disks.index(imu.disk) != i:
            out.append(ConfigIssue(f"{base}[{i}].disk", f"duplicate end disk {imu.disk}"))
        if imu.disk > dev.arm_sections:
            out.append(
                ConfigIssue(f"{base}[{i}].disk", f"end disk {imu.disk} > devices.arm_sections ({dev.arm_sections})")
            )
    missing = sorted(set(range(1, dev.arm_sections + 1)) - set(disks))
    if missing:
        out.append(ConfigIssue(base, f"no IMU for end disk(s) {missing}: one IMU per section"))
    by_link: dict[tuple[object, ...], list[int]] = defaultdict(list)
    for i, imu in enumerate(dev.imus):
        by_link[imu.link_spec.endpoint].append(i)
    for idx in by_link.values():
        if len(idx) < 2:
            continue
        group = [dev.imus[i] for i in idx]
        link = group[0].link
        if any(g.protocol is ImuProtocol.SERIAL_STREAM for g in group):
            out.append(
                ConfigIssue(
                    f"{base}[{idx[1]}].link",
                    f"{link!r} is shared by {len(idx)} IMUs; only Modbus IMUs can share a bus (streams would collide)",
                )
            )
            continue
        if len({g.baud for g in group}) > 1:
            out.append(ConfigIssue(f"{base}[{idx[1]}].baud", f"IMUs sharing {link!r} must use one baud"))
        addrs = [g.modbus_address for g in group]
        for k, a in enumerate(addrs):
            if addrs.index(a) != k:
                out.append(
                    ConfigIssue(f"{base}[{idx[k]}].modbus_address", f"Modbus address 0x{a:02X} used twice on {link!r}")
                )
    return out


def _link_sharing_issues(dev: DevicesConfig) -> list[ConfigIssue]:
    """No two devices on one link (Modbus IMUs among themselves excepted), no two sockets on one port."""
    out: list[ConfigIssue] = []
    owners: dict[tuple[object, ...], str] = {}
    ports: dict[int, str] = {}
    entries = [("devices.servo_bus.link", dev.servo_bus.link)]
    entries += [(f"devices.imus[{i}].link", imu.link) for i, imu in enumerate(dev.imus)]
    entries += [("devices.flight_board.link", dev.flight_board.link), ("devices.odometry.link", dev.odometry.link)]
    for path, link in entries:
        endpoint = parse_link(link).endpoint
        prev = owners.get(endpoint)
        if prev is not None and not (prev.startswith("devices.imus") and path.startswith("devices.imus")):
            out.append(ConfigIssue(path, f"link {link!r} is already used by {prev}"))
        owners.setdefault(endpoint, path)
    for path, spec in (
        ("devices.flight_board.link", dev.flight_board.link_spec),
        ("devices.odometry.link", dev.odometry.link_spec),
    ):
        if spec.kind is LinkScheme.UDP and spec.port is not None:
            if spec.port in ports:
                out.append(ConfigIssue(path, f"UDP port {spec.port} is already bound by {ports[spec.port]}"))
            ports.setdefault(spec.port, path)
    return out


def _mavlink_name_issues(dev: DevicesConfig) -> list[ConfigIssue]:
    known = mavlink_message_names()
    out = []
    for field in ("message_intervals", "outgoing"):
        for name in getattr(dev.flight_board, field):
            if name not in known:
                out.append(ConfigIssue(f"devices.flight_board.{field}.{name}", "unknown MAVLink message name"))
    return out


def _loop_issues(loops: LoopsConfig) -> list[ConfigIssue]:
    out: list[ConfigIssue] = []
    for name in TASK_NAMES:
        spec = loops.tasks()[name]
        path = f"loops.{name}"
        div = exact_divider(loops.master_hz, spec.rate_hz)
        if spec.rate_hz > loops.master_hz:
            out.append(
                ConfigIssue(
                    f"{path}.rate_hz", f"{spec.rate_hz:g} Hz is faster than the master tick ({loops.master_hz:g} Hz)"
                )
            )
        elif div is None:
            lo, hi = nearest_rates(loops.master_hz, spec.rate_hz)
            out.append(
                ConfigIssue(
                    f"{path}.rate_hz",
                    f"{spec.rate_hz:g} Hz does not divide the {loops.master_hz:g} Hz"
                    f" master tick (÷{loops.master_hz / spec.rate_hz:.3g}); "
                    f"nearest: {lo:.4g} Hz (÷{round(loops.master_hz / lo)})"
                    f" or {hi:.4g} Hz (÷{round(loops.master_hz / hi)})",
                )
            )
        elif spec.phase >= div:
            out.append(ConfigIssue(f"{path}.phase", f"phase {spec.phase} must be below the divider {div}"))
    if loops.tension.rate_hz > loops.speed.rate_hz:
        out.append(
            ConfigIssue(
                "loops.tension.rate_hz",
                "the tension loop reads the loads the speed loop's servo cycle "
                "brings: it cannot run faster than loops.speed",
            )
        )
    return out


def _timeout_issues(cfg: AetConfig) -> list[ConfigIssue]:
    dev, fs = devices_of(cfg), cfg.failsafes
    pairs = [
        (
            "failsafes.imu_stale.after_s",
            fs.imu_stale.after_s,
            "devices.imus[*].stale_timeout_s",
            max(imu.stale_timeout_s for imu in dev.imus),
        ),
        (
            "failsafes.odometry_loss.after_s",
            fs.odometry_loss.after_s,
            "devices.odometry.timeout_s",
            dev.odometry.timeout_s,
        ),
        (
            "failsafes.heartbeat_loss.after_s",
            fs.heartbeat_loss.after_s,
            "devices.flight_board.heartbeat_timeout_s",
            dev.flight_board.heartbeat_timeout_s,
        ),
    ]
    return [
        ConfigIssue(
            path,
            f"{value:g} s is shorter than {other} ({limit:g} s): the failsafe would fire before the "
            "device is marked stale",
        )
        for path, value, other, limit in pairs
        if value < limit
    ]


def _fault_issues(prefix: str, faults: FaultInjection, dev: DevicesConfig) -> list[ConfigIssue]:
    disks = {imu.disk for imu in dev.imus}
    ids = {s.id for s in dev.servo_bus.servos}
    out = [
        ConfigIssue(f"{prefix}.faults.unplugged_imus", f"no IMU on end disk {d}")
        for d in faults.unplugged_imus
        if d not in disks
    ]
    out += [
        ConfigIssue(f"{prefix}.faults.overloaded_servos", f"no servo with id {i}")
        for i in faults.overloaded_servos
        if i not in ids
    ]
    return out


def _physics_issue(prefix: str, physics_hz: float, master_hz: float) -> list[ConfigIssue]:
    if exact_divider(physics_hz, master_hz) is None and exact_divider(master_hz, physics_hz) is None:
        return [
            ConfigIssue(
                f"{prefix}.physics_hz",
                f"{physics_hz:g} Hz is not an integer multiple or divider of the {master_hz:g} Hz master tick",
            )
        ]
    return []


def _sim_issues(cfg: AetConfig) -> list[ConfigIssue]:
    dev = devices_of(cfg)
    out: list[ConfigIssue] = []
    if cfg.sim is not None and cfg.hil is not None:
        out.append(ConfigIssue("hil", "a config is either for the built-in simulation (sim:) or for HIL (hil:)"))
    if cfg.sim is not None:
        links = [("devices.servo_bus.link", dev.servo_bus.link_spec)]
        links += [(f"devices.imus[{i}].link", imu.link_spec) for i, imu in enumerate(dev.imus)]
        links += [
            ("devices.flight_board.link", dev.flight_board.link_spec),
            ("devices.odometry.link", dev.odometry.link_spec),
        ]
        out += [
            ConfigIssue(p, f"the built-in simulation connects in-process: use a memory: link, not {s}")
            for p, s in links
            if s.kind is not LinkScheme.MEMORY
        ]
        out += _fault_issues("sim", cfg.sim.faults, dev)
        out += _physics_issue("sim", cfg.sim.physics_hz, cfg.loops.master_hz)
    if cfg.hil is not None:
        out += _hil_issues(cfg)
        out += _fault_issues("hil", cfg.hil.faults, dev)
        out += _physics_issue("hil", cfg.hil.physics_hz, cfg.loops.master_hz)
    return out


def _hil_issues(cfg: AetConfig) -> list[ConfigIssue]:
    """What aet-hil serves must be what the runtime opens (same pty path, same UDP port)."""
    assert cfg.hil is not None
    serve, dev = cfg.hil.serve, devices_of(cfg)
    out: list[ConfigIssue] = []

    def same(path: str, served: str, used: str) -> None:
        a, b = parse_link(served), parse_link(used)
        if a.kind in (LinkScheme.PTY, LinkScheme.SERIAL, LinkScheme.MEMORY):
            ok = a.endpoint == b.endpoint
        else:
            ok = a.port == b.port and b.kind in (LinkScheme.UDP, LinkScheme.UDPOUT, LinkScheme.TCP)
        if not ok:
            out.append(ConfigIssue(path, f"aet-hil serves {served!r} but the runtime opens {used!r}"))

    same("hil.serve.servo_bus", serve.servo_bus, dev.servo_bus.link)
    same("hil.serve.flight_board", serve.flight_board, dev.flight_board.link)
    same("hil.serve.odometry", serve.odometry, dev.odometry.link)
    for imu in dev.imus:
        served = serve.imus.get(imu.disk)
        if served is None:
            out.append(ConfigIssue("hil.serve.imus", f"no endpoint served for the IMU on end disk {imu.disk}"))
        else:
            same(f"hil.serve.imus.{imu.disk}", served, imu.link)
    return out


def _estimation_issues(cfg: AetConfig) -> list[ConfigIssue]:
    budget = cfg.loops.ekf.budget_us
    if cfg.estimation.attitude.implementation != "filterpy" or budget >= FILTERPY_EKF_BUDGET_US:
        return []
    return [
        ConfigIssue(
            "loops.ekf.budget_us",
            f"{budget:g} µs is below what the filterpy EKF takes per run ({FILTERPY_EKF_BUDGET_US:g} µs): give the ekf "
            "task that budget and a rate the task table can hold (e.g. 250 Hz, configs/sim_filterpy.yaml)",
        )
    ]


def cross_field_issues(cfg: AetConfig) -> list[ConfigIssue]:
    if cfg.devices is None:
        return _loop_issues(cfg.loops) + _estimation_issues(cfg)
    dev = cfg.devices
    issues = _servo_issues(dev) + _imu_issues(dev) + _link_sharing_issues(dev) + _mavlink_name_issues(dev)
    issues += _loop_issues(cfg.loops) + _estimation_issues(cfg) + _timeout_issues(cfg) + _sim_issues(cfg)
    return issues

