"""JSON lines from outside: deep nesting and huge numbers are typed refusals, never RecursionError/ValueError."""

from __future__ import annotations

from typing import Any

import pytest

from aet_rt.control.commands import OperatorCommandError, parse_command
from aet_rt.control.jsonline import MAX_DEPTH, JsonLineError, loads_line
from aet_rt.hil.faults import Command, FaultController

HOSTILE = ["[" * 30_000, '{"a":' * 10_000 + "1" + "}" * 10_000, "[" * 3000 + "]" * 3000, "1" * 5000]


@pytest.mark.parametrize("line", HOSTILE, ids=["open", "objects", "balanced", "digits"])
def test_parse_command_refuses_with_command_error(line: str) -> None:
    with pytest.raises(OperatorCommandError, match="not JSON"):
        parse_command(line)


class _ParseOnly(FaultController):
    def apply(self, cmd: Command) -> dict[str, Any]:
        return {}


@pytest.mark.parametrize("line", HOSTILE, ids=["open", "objects", "balanced", "digits"])
def test_hil_handle_line_never_raises(line: str) -> None:
    reply = _ParseOnly(None).handle_line(line)  # type: ignore[arg-type]
    assert reply["ok"] is False and reply["error"].startswith("not JSON")


def test_depth_limit_is_exact_and_ignores_brackets_in_strings() -> None:
    assert loads_line("[" * MAX_DEPTH + "]" * MAX_DEPTH) is not None
    with pytest.raises(JsonLineError, match=f"nested deeper than {MAX_DEPTH} levels"):
        loads_line("[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1))
    assert loads_line('{"s": "' + "[" * 1000 + '\\"{"}') == {"s": "[" * 1000 + '"{'}
    assert parse_command(b'{"cmd": "status"}').cmd == "status"
