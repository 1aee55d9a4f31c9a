"""What a UART receives when the transmitter runs at another baud rate: the line waveform, resampled.

The bytes are drawn as an 8N1 waveform at the transmitter's rate (idle high, start bit low, 8 data bits LSB first,
stop bit high) and read back the way a UART does at its own rate: wait for a falling edge, sample the middle of
each bit, check the stop bit. The result is deterministic garbage (or nothing), as on a real mis-set bus.
"""

from __future__ import annotations

BITS = 10  # start + 8 data + stop


def _waveform(data: bytes) -> list[int]:
    bits: list[int] = []
    for byte in data:
        bits.append(0)
        bits.extend((byte >> k) & 1 for k in range(8))
        bits.append(1)
    return bits


def resample(data: bytes, tx_baud: float, rx_baud: float) -> bytes:
    """Bytes a receiver at ``rx_baud`` decodes from ``data`` sent at ``tx_baud`` (framing errors kept, as most
    UARTs deliver the byte and only flag it)."""
    if tx_baud == rx_baud or not data:
        return bytes(data)
    bits = _waveform(data)
    n = len(bits)
    ratio = tx_baud / rx_baud  # one receiver bit, in transmitter bit times

    def level(x: float) -> int:
        i = int(x)
        return bits[i] if 0 <= i < n else 1

    out = bytearray()
    pos = 0.0
    while True:
        edge = _next_falling_edge(bits, pos)
        if edge is None:
            return bytes(out)
        if level(edge + 0.5 * ratio) != 0:  # a glitch, not a start bit
            pos = edge + 0.5 * ratio
            continue
        value = 0
        for k in range(8):
            value |= level(edge + (k + 1.5) * ratio) << k
        out.append(value)
        pos = edge + 9.5 * ratio


def _next_falling_edge(bits: list[int], pos: float) -> int | None:
    """First transmitter bit index ≥ ``pos`` where the line goes from high to low."""
    j = max(0, int(pos) + (0 if pos == int(pos) else 1))
    for i in range(j, len(bits)):
        if bits[i] == 0 and (i == 0 or bits[i - 1] == 1):
            return i
    return None
