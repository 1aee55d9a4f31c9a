"""A seeded mutational input generator: valid frames, damaged the ways a serial line and a bug damage them."""

from __future__ import annotations

import random

INTERESTING = bytes([0x00, 0x01, 0x7F, 0x80, 0xFE, 0xFF, 0x55, 0xAA, 0xFD, 0x03, 0x10, 0x50])


class Mutator:
    """Builds fuzz inputs from seed frames: bit flips, byte swaps, insertions, deletions, splices."""

    def __init__(self, seeds: list[bytes], rng: random.Random, max_len: int = 2048) -> None:
        self.seeds = [s for s in seeds if s] or [b"\x00"]
        self.rng = rng
        self.max_len = max_len

    def next(self) -> bytes:
        rng = self.rng
        if rng.random() < 0.05:
            return rng.randbytes(rng.randrange(0, 300))
        data = bytearray()
        for _ in range(rng.randrange(1, 7)):
            frame = bytearray(rng.choice(self.seeds))
            if rng.random() < 0.6:
                for _ in range(rng.randrange(1, 4)):
                    frame = self._mutate(frame)
            data += frame
            if rng.random() < 0.2:
                data += rng.randbytes(rng.randrange(1, 8))
        return bytes(data[: self.max_len])

    def _mutate(self, frame: bytearray) -> bytearray:
        rng = self.rng
        op = rng.randrange(8)
        n = len(frame)
        if n == 0:
            return bytearray(rng.randbytes(rng.randrange(1, 16)))
        pos = rng.randrange(n)
        if op == 0:  # bit flip
            frame[pos] ^= 1 << rng.randrange(8)
        elif op == 1:  # interesting byte (headers, lengths, extremes)
            frame[pos] = rng.choice(INTERESTING)
        elif op == 2:  # random byte
            frame[pos] = rng.randrange(256)
        elif op == 3:  # insertion
            frame[pos:pos] = rng.randbytes(rng.randrange(1, 9))
        elif op == 4:  # deletion
            del frame[pos : pos + rng.randrange(1, 9)]
        elif op == 5:  # truncation
            del frame[pos:]
        elif op == 6:  # splice with another seed
            other = rng.choice(self.seeds)
            cut = rng.randrange(len(other) + 1)
            frame = frame[:pos] + bytearray(other[cut:])
        else:  # duplicate a run (repeated headers, echoes)
            end = min(n, pos + rng.randrange(1, 12))
            frame[pos:pos] = frame[pos:end]
        return frame
