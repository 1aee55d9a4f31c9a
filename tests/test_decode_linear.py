"""aet-decode on a capture with no frame in it: skipped bytes stream in bounded pieces, so the work per byte and
the memory do not grow with the length of the run (counted in records and their sizes, not timed)."""

from __future__ import annotations

import argparse
import io
from pathlib import Path

import pytest

from aet_rt.cli import decode
from aet_rt.cli.hexinput import MAX_LINE


class _Counting(io.StringIO):
    """Keeps only the count and the longest of the lines written (a 2 MB run would be a 6 MB line before)."""

    def __init__(self) -> None:
        super().__init__()
        self.lines = 0
        self.longest = 0

    def write(self, text: str) -> int:
        for line in text.splitlines():
            self.lines += 1
            self.longest = max(self.longest, len(line))
        return len(text)


def _decode(path: Path, protocol: str, summary: bool = False) -> _Counting:
    out = _Counting()
    args = argparse.Namespace(protocol=protocol, direction=None, summary=summary, hex=False, file=str(path))
    assert decode.run(args, out) == 0
    return out


@pytest.mark.parametrize(("protocol", "small"), [("sts", 1 << 19), ("wit", 1 << 19), ("mavlink", 1 << 18)])
def test_skipped_bytes_come_in_bounded_pieces(tmp_path: Path, protocol: str, small: int) -> None:
    runs = {}
    for n in (small, 4 * small):
        path = tmp_path / f"zeros_{n}.bin"
        path.write_bytes(bytes(n))
        runs[n] = _decode(path, protocol)
    a, b = runs[small], runs[4 * small]
    assert a.lines == small // decode.SKIP_PIECE and b.lines == 4 * a.lines  # linear: pieces ∝ bytes
    assert max(a.longest, b.longest) < 3 * decode.SKIP_PIECE + 200  # one piece's hex, whatever the length


def test_pieces_do_not_depend_on_read_size(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "zeros.bin"
    path.write_bytes(bytes(3 * decode.SKIP_PIECE + 100))
    plain = io.StringIO()
    args = argparse.Namespace(protocol="sts", direction=None, summary=False, hex=False, file=str(path))
    decode.run(args, plain)
    monkeypatch.setattr(decode, "CHUNK", 1000)
    small_reads = io.StringIO()
    decode.run(args, small_reads)
    assert plain.getvalue() == small_reads.getvalue() and plain.getvalue().count("\n") == 4


def test_summary_of_a_frameless_capture_counts_pieces(tmp_path: Path) -> None:
    path = tmp_path / "zeros.bin"
    path.write_bytes(bytes(1 << 20))
    out = _decode(path, "sts", summary=True)
    assert out.lines == 1 and out.longest < 1000  # the summary alone: counts, no hex


def test_a_hex_line_longer_than_the_cap_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "one_line.txt"
    path.write_text("00" * (MAX_LINE // 2 + 1) + "\n", encoding="utf-8")
    assert decode.main(["--protocol", "sts", "--hex", "--summary", str(path)]) == 2
    assert f"longer than {MAX_LINE} characters" in capsys.readouterr().err
    ok = tmp_path / "at_cap.txt"
    ok.write_text("00" * (MAX_LINE // 2) + "\n", encoding="utf-8")
    assert decode.main(["--protocol", "sts", "--hex", "--summary", str(ok)]) == 0
