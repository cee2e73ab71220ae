"""CoinFT serial framing: an incremental, resynchronising parser (pure; no I/O).

Three wire formats exist (SPEC 2 and the public Teensy bridge):

- ``dual`` (the public Teensy firmware, both fingers on one port): ``0x00 0x00`` then 12
  little-endian uint16 for the left sensor and 12 for the right; 50 bytes per frame.
- ``teensy-single`` (the same firmware built for one sensor): ``0x00 0x00`` then 12 uint16;
  26 bytes per frame.
- ``single`` (the older per-sensor framing, also what each CoinFT sends the Teensy): ``0x02``,
  12 little-endian uint16, ``0x03``; 26 bytes per frame.

Neither format has a checksum, and every marker byte is also a legal payload byte (``0x00 0x00``
is a count of 0, or 256 followed by a low byte of 0; ``0x02`` and ``0x03`` are the high byte of
counts 512..1023). What makes a frame trustworthy is therefore its structure: a frame is accepted
only when the NEXT frame's header follows exactly one frame length (50 or 26 bytes) after its
own header (and, for ``single``, its ``0x03`` trailer sits 25 bytes after its ``0x02``).
Trade-off: the newest frame is held back for one frame period (2.8 ms at 360 Hz), and the last
frame before a stretch of garbage, an idle command or a hang-up is discarded (nothing proves it
complete); in exchange a torn frame (a header, then fewer bytes than a frame, then the next
frame) is not delivered as a corrupt sample.

The scan is leftmost-first: after garbage the parser tries each header candidate in order and
skips one byte past a rejected one, so it never jumps over the start of a real frame.

Guarantee (tested with hypothesis in ``tests/sensors/coinft/test_framing.py``). Split the
byte stream into intact frames and noise (anything else: garbage, torn frames). Call a byte
position *exposed* unless it lies strictly inside an intact frame that the parser accepts
(an intact frame followed by a header: ``0x02``, or ``0x00 0x00``). Call the stream *unforged*
when no exposed position other than an intact frame's first byte starts a valid-looking
frame (a header there and one frame length later; for ``single`` also ``0x03`` 25 bytes
later). For every unforged stream, however it is split into ``feed`` calls, the parser
returns exactly the intact frames that are followed by a header, byte for byte and in order,
and nothing else. For any stream at all it never raises, and every byte fed is accounted for:
``frame_bytes * frames + dropped_bytes + pending_bytes == bytes_in``.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

CHANNELS_PER_SENSOR = 12  # SPEC 2: 12 capacitance channels per CoinFT


class Framing(enum.StrEnum):
    """Wire format of the CoinFT serial stream (SPEC 2)."""

    DUAL = "dual"
    TEENSY_SINGLE = "teensy-single"
    SINGLE = "single"

    @property
    def frame_bytes(self) -> int:
        """Bytes per frame on the wire, markers included."""
        return 50 if self is Framing.DUAL else 26

    @property
    def sensors(self) -> int:
        """How many CoinFT sensors one frame carries."""
        return 2 if self is Framing.DUAL else 1

    @property
    def header_only(self) -> bool:
        """Whether frames are marked by the ``0x00 0x00`` header alone (no trailer)."""
        return self is not Framing.SINGLE


_DUAL_HEADER = b"\x00\x00"
_SINGLE_HEADER = b"\x02"
_SINGLE_TRAILER = 0x03


def encode_frame(counts: np.ndarray, framing: Framing | str = Framing.DUAL) -> bytes:
    """Bytes of one frame carrying ``counts`` ((sensors, 12) or (sensors*12,) integers in 0..65535)."""
    framing = Framing(framing)
    values = np.asarray(counts)
    if values.size != framing.sensors * CHANNELS_PER_SENSOR:
        raise ValueError(
            f"counts must hold {framing.sensors * CHANNELS_PER_SENSOR} values for framing '{framing}', got shape {values.shape}"
        )
    if np.any(values < 0) or np.any(values > 0xFFFF):
        raise ValueError("counts must lie in 0..65535 (uint16 on the wire)")
    payload = values.astype("<u2").reshape(-1).tobytes()
    if framing.header_only:
        return _DUAL_HEADER + payload
    return _SINGLE_HEADER + payload + bytes([_SINGLE_TRAILER])


@dataclass
class ParserStats:
    """Running counters of a :class:`FrameParser`.

    Attributes:
        bytes_in: bytes fed so far.
        frames: frames accepted.
        dropped_bytes: bytes discarded (garbage, torn or unconfirmed frames).
        dropped_frames: estimated frames lost: each contiguous run of discarded bytes counts as
            ``ceil(run / frame_bytes)`` frames, booked when the next good frame arrives (or on
            :meth:`FrameParser.flush`).
        resyncs: contiguous runs of discarded bytes, i.e. how often the parser lost the frame
            alignment and found it again.
    """

    bytes_in: int = 0
    frames: int = 0
    dropped_bytes: int = 0
    dropped_frames: int = 0
    resyncs: int = 0


class FrameParser:
    """Incremental CoinFT frame parser: ``feed(bytes) -> (n, sensors, 12) uint16 counts``."""

    def __init__(self, framing: Framing | str = Framing.DUAL) -> None:
        self.framing = Framing(framing)
        self.stats = ParserStats()
        self._buffer = bytearray()
        self._dropped_run = 0  # discarded bytes since the last accepted frame

    @property
    def pending_bytes(self) -> int:
        """Bytes held back while waiting to decide (at most a frame and a header)."""
        return len(self._buffer)

    def feed(self, data: bytes | bytearray | memoryview) -> np.ndarray:
        """Consume ``data``; return the frames completed by it as (n, sensors, 12) uint16 counts."""
        self.stats.bytes_in += len(data)
        buffer = self._buffer
        buffer += data
        payloads, consumed = self._scan(buffer)
        del buffer[:consumed]
        counts = np.frombuffer(b"".join(payloads), dtype="<u2")
        return counts.astype(np.uint16).reshape(-1, self.framing.sensors, CHANNELS_PER_SENSOR)

    def flush(self) -> None:
        """Discard the pending bytes (counted as dropped); call at end of stream or after a reconnect."""
        self._drop(len(self._buffer))
        self._buffer.clear()
        self._book_dropped_run()

    def _drop(self, n: int) -> None:
        if n > 0:
            self.stats.dropped_bytes += n
            self._dropped_run += n

    def _book_dropped_run(self) -> None:
        if self._dropped_run:
            self.stats.dropped_frames += -(-self._dropped_run // self.framing.frame_bytes)
            self.stats.resyncs += 1
            self._dropped_run = 0

    def _accept(self) -> None:
        self._book_dropped_run()
        self.stats.frames += 1

    def _scan(self, buffer: bytearray) -> tuple[list[bytes], int]:
        """Accept each frame whose structure is whole and whose successor's header follows it."""
        payloads: list[bytes] = []
        size = len(buffer)
        frame = self.framing.frame_bytes
        header = _DUAL_HEADER if self.framing.header_only else _SINGLE_HEADER
        trailer = 0 if self.framing.header_only else 1
        pos = 0
        while True:
            start = buffer.find(header, pos)
            if start < 0:
                # A trailing 0x00 may be the first half of the next ``0x00 0x00`` header: keep it.
                partial = self.framing.header_only and size > pos and buffer[size - 1] == 0
                keep_from = size - 1 if partial else size
                self._drop(keep_from - pos)
                return payloads, keep_from
            self._drop(start - pos)
            pos = start
            if size < start + frame + len(header):
                return payloads, pos
            whole = not trailer or buffer[start + frame - 1] == _SINGLE_TRAILER
            if whole and buffer[start + frame : start + frame + len(header)] == header:
                payloads.append(bytes(buffer[start + len(header) : start + frame - trailer]))
                self._accept()
                pos = start + frame
            else:
                self._drop(1)
                pos = start + 1
