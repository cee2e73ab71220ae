"""CoinFT reader: a thread that streams frames from the serial port into a bounded ring buffer.

The thread owns the port; callers only copy out of the ring, so no read ever blocks on the
device. Every sample carries a host timestamp (``time.monotonic``) and the wall-clock time of
the same instant (one anchor pair taken at start, so wall time is as steady as the monotonic
clock). A frame is stamped with the time of the read that completed it; frames completed by
the same read are spaced back in time by the nominal period.

Failures never pass silently: a hang-up (cable pulled) or a device that sends no frame for
``frame_timeout_s`` stops the thread with a :class:`CoinFTError`, which the next read raises
once the samples already buffered have been handed out. They stay in :meth:`history`.
"""

from __future__ import annotations

import contextlib
import errno
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Self

import numpy as np

from lerobot_umift.background import BackgroundLoop
from lerobot_umift.features import FINGERS
from lerobot_umift.sensors.coinft.calibration import WRENCH_DIM, CoinFTCalibration, load_calibration
from lerobot_umift.sensors.coinft.errors import (
    CoinFTDisconnectedError,
    CoinFTError,
    CoinFTNoFramesError,
    CoinFTPortError,
)
from lerobot_umift.sensors.coinft.framing import CHANNELS_PER_SENSOR, FrameParser, Framing
from lerobot_umift.sensors.coinft.processing import TARE_SAMPLES, TARE_SKIP_SAMPLES, causal_moving_average, tare_offsets

# The silence limit's default (CoinFTReaderConfig.frame_timeout_s), shared by the recording settings.
DEFAULT_FRAME_TIMEOUT_S = 0.4
COMMAND_START = "s"
COMMAND_IDLE = "i"
# how long start() waits after idling a device before flushing what it sent (frames take 2.8 ms)
IDLE_SETTLE_S = 0.02
COMMAND_TARE = "t"
MIN_STAMP_STEP_S = 1e-5
"""The least gap between two stamps: a late burst's back-spread stamps are pushed past the previous
sample by this much each. The per-finger CSV keeps microseconds, so a step under 1 us could print
two samples at one time; 10 us stays ordered there and is 0.4 % of the 360 Hz period."""


def arrival_stamps(now_s: float, count: int, period_s: float, last_stamp_s: float) -> np.ndarray:
    """Stamps for ``count`` frames read at ``now_s``: spread back one period apart from ``now_s``,
    each at least :data:`MIN_STAMP_STEP_S` after the one before (and after ``last_stamp_s``)."""
    stamps = now_s - period_s * np.arange(count - 1, -1, -1)
    return np.maximum(stamps, last_stamp_s + MIN_STAMP_STEP_S * np.arange(1, count + 1))


@dataclass
class CoinFTReaderConfig:
    """How to read one CoinFT port.

    Args:
        port: serial device (``/dev/ttyACM0`` for the Teensy bridge).
        framing: wire format (``dual``: the public Teensy bridge with both fingers; ``teensy-single``;
            ``single``: the older per-sensor ``0x02 .. 0x03`` framing).
        fingers: names of the sensors in frame order; default ``("left", "right")`` for ``dual``
            and ``("left",)`` otherwise.
        left_calibration / right_calibration: calibration files (see ``load_calibration``); a
            finger without one yields raw and tared counts, and NaN wrenches.
        baudrate: line rate; ignored by USB CDC devices (the Teensy), used by UART adapters.
        sample_rate_hz: nominal frame rate, used only to space the stamps of frames that arrive
            in one read (SPEC 2: about 360 Hz).
        buffer_samples: ring buffer length (default 10 s at 360 Hz).
        tare_samples: samples at rest collected for the tare at start (SPEC 2 public code: 1000);
            0 disables the host tare (counts pass untared).
        tare_skip_samples: leading samples of the tare window that are ignored (public: 10).
        moving_average_samples: causal moving average over this many wrench samples; 1 = off
            (the public data collection used 10, SPEC 2).
        frame_timeout_s: a device that sends no frame this long is reported as silent. 0.4 s so
            that with the poll interval the error arrives within 0.5 s of the last frame.
        poll_s: longest time the thread waits in one serial read.
        send_start: send ``s`` after opening (and ``i`` when stopping).
    """

    port: str
    framing: str = Framing.DUAL.value
    fingers: tuple[str, ...] | None = None
    left_calibration: str | None = None
    right_calibration: str | None = None
    baudrate: int = 115200
    sample_rate_hz: float = 360.0
    buffer_samples: int = 3600
    tare_samples: int = TARE_SAMPLES
    tare_skip_samples: int = TARE_SKIP_SAMPLES
    moving_average_samples: int = 1
    frame_timeout_s: float = DEFAULT_FRAME_TIMEOUT_S
    poll_s: float = 0.005
    send_start: bool = True

    def __post_init__(self) -> None:
        if not self.port:
            raise ValueError("port must name a serial device, e.g. /dev/ttyACM0")
        try:
            framing = Framing(self.framing)
        except ValueError:
            raise ValueError(f"framing must be one of {[f.value for f in Framing]}, got {self.framing!r}") from None
        self.framing = framing.value
        if self.fingers is None:
            self.fingers = FINGERS[: framing.sensors]
        self.fingers = tuple(self.fingers)
        if len(self.fingers) != framing.sensors or len(set(self.fingers)) != len(self.fingers):
            raise ValueError(
                f"fingers must name {framing.sensors} distinct sensor(s) for framing '{framing}', got {self.fingers}"
            )
        if self.sample_rate_hz <= 0:
            raise ValueError(f"sample_rate_hz must be positive, got {self.sample_rate_hz}")
        if self.buffer_samples < 1:
            raise ValueError(f"buffer_samples must be >= 1, got {self.buffer_samples}")
        if self.tare_samples < 0 or (self.tare_samples and not 0 <= self.tare_skip_samples < self.tare_samples):
            raise ValueError(
                f"tare_skip_samples must lie in [0, tare_samples) (got {self.tare_skip_samples} and {self.tare_samples}); "
                "tare_samples=0 disables the tare"
            )
        if self.moving_average_samples < 1:
            raise ValueError(f"moving_average_samples must be >= 1 (1 = off), got {self.moving_average_samples}")
        if self.frame_timeout_s <= 0:
            raise ValueError(f"frame_timeout_s must be positive, got {self.frame_timeout_s}")
        if not 0 < self.poll_s <= self.frame_timeout_s:
            raise ValueError(f"poll_s must lie in (0, frame_timeout_s], got {self.poll_s}")
        for finger in ("left", "right"):
            path = getattr(self, f"{finger}_calibration")
            if path is not None and finger not in self.fingers:
                raise ValueError(f"{finger}_calibration is set but this port carries only {self.fingers}")


@dataclass(frozen=True)
class CoinFTSamples:
    """A batch of samples, oldest first (N samples of S sensors).

    Attributes:
        seq: sample numbers since the reader was created (gaps only if the ring overran).
        t_monotonic_s: host ``time.monotonic`` at arrival.
        t_wall_s: wall-clock time (``time.time`` scale) of the same instants.
        raw_counts: (N, S, 12) uint16 as sent by the device.
        counts_tared: (N, S, 12) raw minus the tare; NaN while the tare is being measured.
        wrench: (N, S, 6) [Fx, Fy, Fz, Mx, My, Mz] in N and N·m in each sensor's frame; NaN
            without a tare or a calibration.
        fingers: sensor names in axis-1 order.
        missed: samples that left the ring buffer before this read could copy them.
    """

    seq: np.ndarray
    t_monotonic_s: np.ndarray
    t_wall_s: np.ndarray
    raw_counts: np.ndarray
    counts_tared: np.ndarray
    wrench: np.ndarray
    fingers: tuple[str, ...]
    missed: int = 0

    def __len__(self) -> int:
        return len(self.seq)

    def wrench_of(self, finger: str) -> np.ndarray:
        """(N, 6) wrenches of one finger."""
        return self.wrench[:, self._index(finger)]

    def counts_of(self, finger: str) -> np.ndarray:
        """(N, 12) tared counts of one finger."""
        return self.counts_tared[:, self._index(finger)]

    @property
    def left(self) -> np.ndarray:
        """(N, 6) left-finger wrenches."""
        return self.wrench_of("left")

    @property
    def right(self) -> np.ndarray:
        """(N, 6) right-finger wrenches."""
        return self.wrench_of("right")

    def _index(self, finger: str) -> int:
        try:
            return self.fingers.index(finger)
        except ValueError:
            raise KeyError(f"no sensor named {finger!r}; this stream carries {self.fingers}") from None


@dataclass
class ReaderStats:
    """Health of the stream, for display and logs."""

    frames: int
    dropped_frames: int
    dropped_bytes: int
    resyncs: int
    bytes_in: int
    rate_hz: float
    last_frame_age_s: float
    tared: bool
    error: str | None = None


class _Ring:
    """Fixed-size sample store; slot ``seq % capacity`` holds sample ``seq``."""

    def __init__(self, capacity: int, sensors: int) -> None:
        self.capacity = capacity
        self.count = 0
        self.t = np.zeros(capacity)
        self.raw = np.zeros((capacity, sensors, CHANNELS_PER_SENSOR), np.uint16)
        self.tared = np.zeros((capacity, sensors, CHANNELS_PER_SENSOR), np.float32)
        self.wrench = np.zeros((capacity, sensors, WRENCH_DIM))

    def append(self, t: np.ndarray, raw: np.ndarray, tared: np.ndarray, wrench: np.ndarray) -> None:
        n = len(t)
        if n > self.capacity:  # only the newest fit
            t, raw, tared, wrench = t[-self.capacity :], raw[-self.capacity :], tared[-self.capacity :], wrench[-self.capacity :]
            self.count += n - self.capacity
            n = self.capacity
        slots = (self.count + np.arange(n)) % self.capacity
        self.t[slots], self.raw[slots], self.tared[slots], self.wrench[slots] = t, raw, tared, wrench
        self.count += n

    def since(self, seq: int) -> tuple[np.ndarray, int]:
        """Sequence numbers of the stored samples newer than ``seq`` - 1, and how many were lost."""
        oldest = max(0, self.count - self.capacity)
        start = max(seq, oldest)
        return np.arange(start, self.count), max(0, oldest - seq)


class CoinFTReader:
    """Streams one CoinFT port (one or two sensors) in a background thread; reads never block."""

    def __init__(self, config: CoinFTReaderConfig, calibrations: dict[str, CoinFTCalibration] | None = None) -> None:
        self.config = config
        self.framing = Framing(config.framing)
        self.fingers: tuple[str, ...] = tuple(config.fingers)
        self.calibrations: dict[str, CoinFTCalibration] = {}
        for finger in ("left", "right"):
            path = getattr(config, f"{finger}_calibration")
            if path is not None:
                self.calibrations[finger] = load_calibration(Path(path))
        self.calibrations.update(calibrations or {})
        unknown = set(self.calibrations) - set(self.fingers)
        if unknown:
            raise ValueError(f"calibrations given for {sorted(unknown)}, but this port carries {self.fingers}")
        sensors = self.framing.sensors
        self._ring = _Ring(config.buffer_samples, sensors)
        self._lock = threading.Lock()
        self._parser = FrameParser(self.framing)
        self._serial = None
        self._read_loop = BackgroundLoop(self._run, name=f"coinft-{config.port}", join_timeout_s=1.0)
        self._error: CoinFTError | None = None
        self._cursor = 0
        self._tare: np.ndarray | None = None if config.tare_samples else np.zeros((sensors, CHANNELS_PER_SENSOR))
        self._tare_acc: list[np.ndarray] = []
        self._tare_seen = 0
        self._ma_history = np.zeros((0, sensors, WRENCH_DIM))
        self._anchor_monotonic = time.monotonic()
        self._anchor_wall = time.time()
        self._last_frame_t = self._anchor_monotonic
        self._last_stamp = -np.inf
        self._expect_frames = False

    # ---------------------------------------------------------------- lifecycle
    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        """Whether the reader thread is alive."""
        return self._read_loop.running

    def start(self) -> CoinFTReader:
        """Open the port, send ``i`` then ``s`` (a stream that starts at a frame boundary) and start the reader thread.

        Raises :class:`CoinFTPortError` at once when the port cannot be opened. With ``send_start=False``
        nothing is sent: the device streams on its own.
        """
        if self.running:
            return self
        self._serial = self._open_port(self.config.port)
        self._error = None
        if self.config.send_start:
            # A device left streaming (a crashed process, a reconnect) would be picked up mid-frame, where
            # the header-only framings can lock onto a false alignment: idle it first, so that after the
            # flush below its stream starts at a frame boundary.
            with contextlib.suppress(Exception):
                self._serial.write(COMMAND_IDLE.encode())
            time.sleep(IDLE_SETTLE_S)
        # Stale bytes from before we listened; some adapters cannot flush, which is harmless.
        with contextlib.suppress(Exception):
            self._serial.reset_input_buffer()
        self._last_frame_t = time.monotonic()
        self._expect_frames = True  # a device left streaming (send_start=False) must stream too
        if self.config.send_start:
            self.send_command(COMMAND_START)
        self._read_loop.start()
        return self

    def stop(self) -> None:
        """Send ``i``, stop the thread and close the port; safe to call twice or after a failure."""
        self._read_loop.request_stop()
        if self._serial is not None and self.config.send_start:
            # Also after a failure (a wrong framing leaves the device streaming); the device may already
            # be gone, and stopping must not fail.
            with contextlib.suppress(Exception):
                self._serial.write(COMMAND_IDLE.encode())  # bounded by write_timeout; no flush (tcdrain has none)
        self._read_loop.join()
        if self._serial is not None:
            with contextlib.suppress(Exception):
                self._serial.close()
            self._serial = None

    def reconnect(self, port: str | None = None) -> CoinFTReader:
        """Stop, reopen (optionally on a new ``port``, e.g. after re-enumeration) and stream again.

        The ring buffer, the sample numbering and the tare are kept: the sensor is the same.
        """
        self.stop()
        if port is not None:
            self.config.port = port
        with self._lock:
            self._parser.flush()  # bytes of the old link cannot complete a frame of the new one
            self._ma_history = self._ma_history[:0]
        self._error = None
        return self.start()

    def _open_port(self, port: str):
        import serial

        try:
            handle = serial.Serial(port, baudrate=self.config.baudrate, timeout=self.config.poll_s, write_timeout=0.5)
        except serial.SerialException as exc:
            raise self._port_error(port, exc) from None
        return handle

    @staticmethod
    def _port_error(port: str, exc: Exception) -> CoinFTPortError:
        code = getattr(exc, "errno", None)
        text = str(exc)
        if code == errno.ENOENT or "No such file" in text:
            hint = "no such device: is the CoinFT plugged in? List ports with `python -m serial.tools.list_ports` and pass --port"
        elif code == errno.EACCES or "Permission denied" in text:
            hint = "permission denied: add yourself to the dialout group (`sudo usermod -aG dialout $USER`, then log in again)"
        elif code == errno.EBUSY or "busy" in text.lower():
            hint = "the port is busy: close the other program using it (another reader, a serial monitor)"
        else:
            hint = f"{text}: check the --port value"
        return CoinFTPortError(f"cannot open CoinFT port {port}: {hint}")

    # ---------------------------------------------------------------- commands
    def send_command(self, command: str) -> None:
        """Send one command byte: ``s`` start streaming, ``i`` idle, ``t`` tare on the sensor."""
        if command not in (COMMAND_START, COMMAND_IDLE, COMMAND_TARE):
            raise ValueError(f"CoinFT commands are 's' (start), 'i' (idle) and 't' (tare), got {command!r}")
        if self._serial is None:
            raise CoinFTError(f"CoinFT on {self.config.port} is not open: call start() first")
        try:
            self._serial.write(command.encode())  # bounded by write_timeout; no flush (tcdrain has none)
        except Exception as exc:  # noqa: BLE001 - serial raises several types for a dead link
            raise CoinFTDisconnectedError(
                f"CoinFT on {self.config.port}: sending {command!r} failed ({exc}): check the cable, then reconnect()"
            ) from None
        if command == COMMAND_IDLE:
            self._expect_frames = False
        elif command == COMMAND_START:
            self._last_frame_t = time.monotonic()
            self._expect_frames = True

    def idle(self) -> None:
        """Ask the device to stop streaming (the silence watchdog is paused until :meth:`stream`)."""
        self.send_command(COMMAND_IDLE)

    def stream(self) -> None:
        """Ask the device to (re)start streaming."""
        self.send_command(COMMAND_START)

    def retare(self) -> None:
        """Measure a new host tare from the next ``tare_samples`` samples (keep the fingers unloaded)."""
        if not self.config.tare_samples:
            raise ValueError("the host tare is disabled (tare_samples=0)")
        with self._lock:
            self._tare = None
            self._tare_acc = []
            self._tare_seen = 0
            self._ma_history = self._ma_history[:0]  # smoothing starts again with the new tare's wrenches

    @property
    def tare(self) -> np.ndarray | None:
        """(S, 12) counts subtracted from the raw counts, or None while it is being measured."""
        with self._lock:
            return None if self._tare is None else self._tare.copy()

    # ---------------------------------------------------------------- reading (never blocks)
    @property
    def error(self) -> CoinFTError | None:
        """The failure that stopped the thread, if any."""
        return self._error

    def check(self) -> None:
        """Raise the reader's failure, if there is one."""
        if self._error is not None:
            raise self._error

    def read_new(self) -> CoinFTSamples:
        """All samples since the previous ``read_new`` call (possibly none).

        After a failure it returns what is left to read, then raises the failure.
        """
        with self._lock:
            seqs, missed = self._ring.since(self._cursor)
            self._cursor = self._ring.count
            samples = self._gather(seqs, missed)
        if len(samples) == 0 and self._error is not None:
            raise self._error
        return samples

    def samples_since(self, seq: int) -> CoinFTSamples:
        """Samples numbered ``seq`` and later (for consumers that keep their own cursor); never raises."""
        with self._lock:
            seqs, missed = self._ring.since(seq)
            return self._gather(seqs, missed)

    def latest(self, n: int = 1) -> CoinFTSamples:
        """The newest ``n`` samples (fewer if not there yet); does not move the ``read_new`` cursor."""
        with self._lock:
            seqs, _ = self._ring.since(max(0, self._ring.count - n))
            return self._gather(seqs, 0)

    def history(self) -> CoinFTSamples:
        """Everything still in the ring buffer."""
        return self.samples_since(0)

    @property
    def sample_count(self) -> int:
        """Samples received since the reader was created."""
        return self._ring.count

    def wait_for_samples(self, count: int, timeout_s: float) -> bool:
        """Wait until ``count`` samples have arrived in total; True if they did. Raises the reader's failure."""
        deadline = time.monotonic() + timeout_s
        while self._ring.count < count:
            self.check()
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.002)
        return True

    def wait_tared(self, timeout_s: float) -> bool:
        """Wait until the host tare is known; True if it is. Raises the reader's failure."""
        deadline = time.monotonic() + timeout_s
        while self._tare is None:
            self.check()
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.005)
        return True

    def stats(self) -> ReaderStats:
        """Frame counts, drops, measured rate over the last second and the age of the newest frame."""
        now = time.monotonic()
        with self._lock:
            p = self._parser.stats
            seqs, _ = self._ring.since(max(0, self._ring.count - int(self.config.sample_rate_hz) - 1))
            recent = self._ring.t[seqs % self._ring.capacity]
            recent = recent[recent > now - 1.0]
            rate = (len(recent) - 1) / (recent[-1] - recent[0]) if len(recent) > 2 and recent[-1] > recent[0] else 0.0
            return ReaderStats(
                frames=p.frames,
                dropped_frames=p.dropped_frames,
                dropped_bytes=p.dropped_bytes,
                resyncs=p.resyncs,
                bytes_in=p.bytes_in,
                rate_hz=float(rate),
                last_frame_age_s=now - self._last_frame_t,
                tared=self._tare is not None,
                error=None if self._error is None else str(self._error),
            )

    def wall_time(self, t_monotonic_s: np.ndarray | float) -> np.ndarray | float:
        """Wall-clock time of monotonic instants, through the reader's anchor pair."""
        return self._anchor_wall + (np.asarray(t_monotonic_s) - self._anchor_monotonic)

    def _gather(self, seqs: np.ndarray, missed: int) -> CoinFTSamples:
        ring, slots = self._ring, seqs % self._ring.capacity
        t = ring.t[slots].copy()
        return CoinFTSamples(
            seq=seqs,
            t_monotonic_s=t,
            t_wall_s=self._anchor_wall + (t - self._anchor_monotonic),
            raw_counts=ring.raw[slots].copy(),
            counts_tared=ring.tared[slots].copy(),
            wrench=ring.wrench[slots].copy(),
            fingers=self.fingers,
            missed=missed,
        )

    # ---------------------------------------------------------------- thread
    def _fail(self, error: CoinFTError) -> None:
        self._error = error

    def _run(self) -> None:
        import serial

        port = self.config.port
        ser = self._serial
        while not self._read_loop.stop_requested.is_set():
            try:
                data = ser.read(max(1, ser.in_waiting))
            except (serial.SerialException, OSError, TypeError, AttributeError) as exc:
                if self._read_loop.stop_requested.is_set():
                    return  # closed under us by stop(): not a failure
                self._fail(
                    CoinFTDisconnectedError(
                        f"CoinFT on {port} disconnected ({exc}): check the USB cable and power, then reconnect()"
                    )
                )
                return
            now = time.monotonic()
            if data:
                with self._lock:
                    counts = self._parser.feed(data)
                    if len(counts):
                        self._ingest(counts, now)
            if self._expect_frames and now - self._last_frame_t > self.config.frame_timeout_s:
                self._fail(self._silence_error(now))
                return

    def _silence_error(self, now: float) -> CoinFTNoFramesError:
        port, timeout = self.config.port, self.config.frame_timeout_s
        stats = self._parser.stats
        if stats.frames == 0 and stats.bytes_in > 0:
            return CoinFTNoFramesError(
                f"CoinFT on {port} sent {stats.bytes_in} bytes but no valid '{self.framing}' frame in {timeout:g} s: "
                f"is the framing right (--framing {'|'.join(f.value for f in Framing)})?"
            )
        return CoinFTNoFramesError(
            f"CoinFT on {port} sent no frame in {timeout:g} s: is the sensor powered and streaming ('s' command)?"
        )

    def _ingest(self, raw: np.ndarray, now: float) -> None:
        n = len(raw)
        period = 1.0 / self.config.sample_rate_hz
        # The parser releases a frame when the next frame's header proves it whole, one period after
        # its own last byte: stamp it when it was complete, not when its successor began.
        t = arrival_stamps(now - period, n, period, self._last_stamp)
        self._last_stamp = float(t[-1])
        self._last_frame_t = now
        raw_f = raw.astype(np.float64)
        tared = np.full(raw.shape, np.nan, np.float64)
        if self._tare is None:
            take = min(n, self.config.tare_samples - self._tare_seen)
            self._tare_acc.append(raw_f[:take])
            self._tare_seen += take
            if self._tare_seen >= self.config.tare_samples:
                self._tare = tare_offsets(np.concatenate(self._tare_acc), self.config.tare_skip_samples, self.config.tare_samples)
                self._tare_acc = []
                tared[take:] = raw_f[take:] - self._tare
        else:
            tared = raw_f - self._tare
        wrench = np.full((n, self.framing.sensors, WRENCH_DIM), np.nan)
        valid = ~np.isnan(tared[:, 0, 0])
        if valid.any():
            for s, finger in enumerate(self.fingers):
                calibration = self.calibrations.get(finger)
                if calibration is not None:
                    wrench[valid, s] = calibration.calibrate(tared[valid, s])
            if self.config.moving_average_samples > 1:
                wrench[valid], self._ma_history = causal_moving_average(
                    self._ma_history, wrench[valid], self.config.moving_average_samples
                )
        self._ring.append(t, raw, tared.astype(np.float32), wrench)
