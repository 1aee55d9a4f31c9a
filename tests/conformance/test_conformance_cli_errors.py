"""What a new user types wrong gets one clear line (file:line where there is a file) and a non-zero exit, never a
traceback: bad YAML and extends, bad arguments, paths that cannot be read or written. In-process, offline."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import pytest

from aet_rt.app.main import main as aet_run
from aet_rt.hil.main import main as aet_hil
from aet_rt.kinematics.calibrate_cli import main as aet_calibrate
from aet_rt.kinematics.workspace_cli import main as aet_workspace

ROOT = Path(__file__).resolve().parents[2]
SIM = str(ROOT / "configs" / "sim.yaml")


def _run(main: Callable[[list[str]], int], argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse
        return int(exc.code or 0)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("extends: nothere.yaml\n", r"cfg.yaml:1: extends: 'nothere.yaml' \(.*nothere.yaml\): no such file"),
        ("", r"cfg.yaml:1: vehicle: Field required"),
        ("devices:\n  servo_bus: [\n", r"cfg.yaml:3: <root>: YAML syntax"),
        ("- a\n", r"cfg.yaml:1: <root>: top level must be a mapping"),
    ],
)
def test_config_errors_name_the_file_and_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, expected: str
) -> None:
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(text, encoding="utf-8")
    assert _run(aet_run, ["--config", str(cfg), "--check"]) == 1
    assert _run(aet_hil, ["--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert len([line for line in err.splitlines() if re.search(expected, line)]) == 2


@pytest.mark.parametrize(
    ("main", "argv", "expected"),
    [
        (aet_run, ["--config", SIM, "--virtual", "--duration", "nan"], "not a positive number of seconds"),
        (aet_run, ["--config", SIM, "--virtual", "--seed", "-1"], "not a seed"),
        (aet_run, ["--config", SIM, "--command-port", "99999"], "not a TCP port"),
        (aet_run, ["--config", SIM, "--virtual", "--duration", "1", "--log", "/proc/no/such/dir/x.log"], "--log"),
        (aet_hil, ["--config", SIM, "--faults-port", "70000"], "a TCP port is 0..65535"),
        (aet_hil, ["--config", SIM, "--duration", "-3"], "must be positive"),
        (aet_calibrate, ["x.csv", "--step", "0"], "must be >= 1"),
        (aet_workspace, ["--out", "/proc/no/such/dir", "--samples", "1000"], "--out /proc/no/such/dir"),
    ],
)
def test_bad_arguments_and_paths(
    capsys: pytest.CaptureFixture[str], main: Callable[[list[str]], int], argv: list[str], expected: str
) -> None:
    assert _run(main, argv) == 2
    err = capsys.readouterr().err
    assert expected in err and "Traceback" not in err


def test_calibrate_refuses_what_would_fail_after_the_fit(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    header = ["Time (s)"] + [f"length_{k} (mm)" for k in range(1, 7)]
    header += [f"end{i}_{a} (degree)" for i in (1, 2, 3) for a in ("pitch", "roll")]
    log = tmp_path / "short.csv"
    log.write_text(",".join(header) + "\n" + "\n".join(",".join([f"{t * 0.01:.2f}"] + ["0"] * 12) for t in range(50)))
    assert _run(aet_calibrate, [str(log)]) == 2
    assert "odd 10-s blocks" in capsys.readouterr().err
    assert _run(aet_calibrate, [str(log), "--lofo"]) == 2
    assert "--lofo needs at least two logs" in capsys.readouterr().err
    assert _run(aet_calibrate, [str(log), "--holdout", str(log), "--write", str(tmp_path / "none.yaml")]) == 2
    assert "not an existing vehicle YAML" in capsys.readouterr().err
