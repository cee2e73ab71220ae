"""A CoinFT device on a pseudo-terminal, speaking the real wire protocol (for tests and demos).

It behaves as the public Teensy bridge does: silent until it receives ``s``, then one frame per
sensor period (360 Hz, SPEC 2) until ``i``; ``t`` is forwarded to the sensors by the real
bridge (they re-zero on board), so the emulator records it and otherwise leaves the counts
alone. Faults of real links can be injected: garbage between frames, torn frames, stalls and a
hang-up (the master side closes, as when the cable is pulled).

The port is the slave side of ``os.openpty()``: open it with pyserial like ``/dev/ttyACM0``.
"""

from __future__ import annotations

import errno
import os
import select
import threading
import time
import tty
from collections.abc import Callable
from typing import Self

import numpy as np

from lerobot_umift.background import BackgroundLoop
from lerobot_umift.sensors.coinft.framing import CHANNELS_PER_SENSOR, Framing, encode_frame

CountsFn = Callable[[int], np.ndarray]


def default_counts(framing: Framing) -> CountsFn:
    """Counts of frame ``i``: a per-channel baseline plus slow oscillations (bytes never 0x00 0x00)."""
    sensors = framing.sensors
    baseline = 20000 + 700 * np.arange(sensors * CHANNELS_PER_SENSOR).reshape(sensors, CHANNELS_PER_SENSOR)
    phases = np.linspace(0.0, 2 * np.pi, sensors * CHANNELS_PER_SENSOR, endpoint=False).reshape(baseline.shape)

    def counts(i: int) -> np.ndarray:
        wave = 300 * np.sin(2 * np.pi * 0.5 * i / 360.0 + phases)
        return (baseline + wave + (i % 7)).astype(np.uint16)

    return counts


class EmulatedCoinFT:
    """A CoinFT bridge on a pty: answers ``s``/``i``/``t`` and streams frames at ``rate_hz``.

    Args:
        framing: wire format to emit.
        rate_hz: frame rate while streaming (SPEC 2: about 360 Hz).
        counts_fn: counts of frame ``i`` as (sensors, 12) uint16; default :func:`default_counts`.
        garbage_every: after every N-th frame, write 1..40 random bytes (0 = never).
        torn_every: every N-th frame is cut short at a random length (0 = never).
        hangup_after_frames: close the line after this many frames (None = never).
        stall_after_frames: stop sending (but keep the line open) after this many frames.
        answers_start: whether ``s`` starts the stream (False emulates a dead sensor behind the bridge).
        streaming: start streaming without waiting for ``s`` (a bridge left streaming).
        seed: seed of the injected garbage and tear lengths.
    """

    def __init__(
        self,
        framing: Framing | str = Framing.DUAL,
        rate_hz: float = 360.0,
        counts_fn: CountsFn | None = None,
        garbage_every: int = 0,
        torn_every: int = 0,
        hangup_after_frames: int | None = None,
        stall_after_frames: int | None = None,
        answers_start: bool = True,
        streaming: bool = False,
        seed: int = 0,
    ) -> None:
        if rate_hz <= 0:
            raise ValueError(f"rate_hz must be positive, got {rate_hz}")
        self.framing = Framing(framing)
        self.rate_hz = rate_hz
        self.counts_fn = counts_fn or default_counts(self.framing)
        self.garbage_every = garbage_every
        self.torn_every = torn_every
        self.hangup_after_frames = hangup_after_frames
        self.stall_after_frames = stall_after_frames
        self.answers_start = answers_start
        self.streaming = streaming
        self._rng = np.random.default_rng(seed)
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line editing: bytes pass unchanged
        os.set_blocking(self._master, False)
        self.port = os.ttyname(self._slave)
        self.commands: list[str] = []
        self.sent_frames: list[np.ndarray] = []  # intact frames, in wire order
        self.sent_times: list[float] = []  # time.monotonic() when each intact frame was written
        self.frames_attempted = 0
        self.overflow_frames = 0  # frames the host did not read fast enough for (pty full)
        self.hung_up = threading.Event()
        self._lock = threading.Lock()
        self._hangup_requested = threading.Event()
        self._device = BackgroundLoop(self._run, name="coinft-emulator")

    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def start(self) -> EmulatedCoinFT:
        """Start answering commands (and streaming, if asked)."""
        self._device.start()
        return self

    def hang_up(self) -> None:
        """Close the line now, as a pulled cable does."""
        # The device thread closes the fd itself: closing it under its select() could let the
        # number be reused by another open file that the thread would then read from.
        self._hangup_requested.set()
        if self._device.running and not self._device.is_current_thread:
            self.hung_up.wait(timeout=1.0)
        else:
            self._close_master()

    def _close_master(self) -> None:
        with self._lock:
            if self._master is not None:
                os.close(self._master)
                self._master = None
        self.hung_up.set()

    def close(self) -> None:
        """Stop the emulator and release both ends of the pty."""
        self._device.stop()
        self._close_master()
        if self._slave is not None:
            os.close(self._slave)
            self._slave = None

    def intact_frames(self) -> list[np.ndarray]:
        """Copy of the intact frames written so far."""
        with self._lock:
            return list(self.sent_frames)

    # ---------------------------------------------------------------- device loop
    def _write(self, data: bytes) -> bool:
        with self._lock:
            if self._master is None:
                return False
            try:
                return os.write(self._master, data) == len(data)
            except BlockingIOError:
                return False
            except OSError as exc:
                if exc.errno in (errno.EIO, errno.EBADF):
                    return False
                raise

    def _handle_commands(self, wait_s: float) -> None:
        master = self._master
        if master is None:
            time.sleep(wait_s)
            return
        try:
            ready, _, _ = select.select([master], [], [], max(0.0, wait_s))
        except (OSError, ValueError):
            return
        if not ready:
            return
        try:
            data = os.read(master, 256)
        except (BlockingIOError, OSError):
            return
        for byte in data.decode("ascii", errors="replace"):
            self.commands.append(byte)
            if byte == "s" and self.answers_start:
                self.streaming = True
            elif byte == "i":
                self.streaming = False

    def _emit_frame(self) -> None:
        i = self.frames_attempted
        self.frames_attempted += 1
        counts = np.asarray(self.counts_fn(i), dtype=np.uint16).reshape(self.framing.sensors, CHANNELS_PER_SENSOR)
        data = encode_frame(counts, self.framing)
        if self.torn_every and i % self.torn_every == self.torn_every - 1:
            self._write(data[: int(self._rng.integers(1, len(data)))])
        elif self._write(data):
            with self._lock:
                self.sent_frames.append(counts)
                self.sent_times.append(time.monotonic())
        else:
            self.overflow_frames += 1
        if self.garbage_every and i % self.garbage_every == self.garbage_every - 1:
            self._write(self._rng.integers(0, 256, size=int(self._rng.integers(1, 41))).astype(np.uint8).tobytes())

    def _run(self) -> None:
        period = 1.0 / self.rate_hz
        next_frame = time.monotonic()
        while not self._device.stop_requested.is_set():
            if self._hangup_requested.is_set():
                self._close_master()
                return
            now = time.monotonic()
            stalled = self.stall_after_frames is not None and self.frames_attempted >= self.stall_after_frames
            if not self.streaming or stalled:
                self._handle_commands(0.01)
                next_frame = time.monotonic()
                continue
            if now < next_frame:
                self._handle_commands(next_frame - now)
                continue
            # Catch up after a scheduling hiccup, but never burst more than 10 frames at once.
            due = min(10, int((now - next_frame) / period) + 1)
            for _ in range(due):
                self._emit_frame()
                if self.hangup_after_frames is not None and self.frames_attempted >= self.hangup_after_frames:
                    self._close_master()
                    return
            next_frame += due * period
            if now - next_frame > 0.1:
                next_frame = now  # fell far behind (loaded machine): do not burst
