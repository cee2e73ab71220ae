"""The handheld UMI-FT as one shared connection: streams in, assembled frames out.

``lerobot-record`` builds a robot and a teleoperator from two configs; both are the same
physical device, so they share one :class:`HandheldDevice` from :func:`acquire_device`
(reference counted by the source's settings). The robot's ``get_observation`` assembles a frame;
the teleoperator's ``get_action`` reads the pose and width of that same frame.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass

from lerobot_umift.recording.assembler import (
    DEFAULT_WRENCH_STALE_AFTER_S,
    AssemblerConfig,
    FrameAssembler,
    HandheldFrame,
    StreamDropout,
    resize_rgbd,
)
from lerobot_umift.sensors.coinft.reader import DEFAULT_FRAME_TIMEOUT_S

logger = logging.getLogger(__name__)

SOURCES = ("replay", "live")


@dataclass(frozen=True)
class HandheldSourceSettings:
    """Where the device's streams come from and how frames are shaped.

    Args:
        source: ``replay`` (a recorded raw session, see lerobot_umift.recording.session) or ``live``.
        session: the session folder for ``replay``.
        replay_speed: replay clock speed (1 = real time).
        fps: frame rate of the dataset.
        image_height, image_width: frames are resized to this (the public live stream is 240x320).
        coinft_port: serial port of the CoinFT Teensy (``live``).
        left_calibration, right_calibration: calibration files of the two fingers (``live``).
        phone_host, phone_port, phone_token: the phone receiver's bind address and shared token (``live``).
        phone_clock_offset_s: laptop time minus phone time (``live``; 0 when the phone is NTP-synchronised).
        width_calibration: ArUco width calibration JSON (``live``); without it the phone must send ``width`` events.
        coinft_frame_timeout_s: a CoinFT that sends no frame this long stops the recording as silent
            (``live``; the reader's 0.4 s default suits the real sensor's 360 Hz). Raise it on a machine
            too loaded to read the port in time.
        wrench_stale_after_s: a frame whose newest finger-wrench sample is older than this stops the
            recording as a dropout (0.1 s: 36 samples at 360 Hz). Raise it with ``coinft_frame_timeout_s``
            on a loaded machine, where the reader may fall behind for longer without losing a sample.
    """

    source: str = "replay"
    session: str | None = None
    replay_speed: float = 1.0
    fps: int = 10
    image_height: int = 240
    image_width: int = 320
    coinft_port: str | None = None
    left_calibration: str | None = None
    right_calibration: str | None = None
    phone_host: str = "127.0.0.1"
    phone_port: int = 5555
    phone_token: str | None = None
    phone_clock_offset_s: float = 0.0
    width_calibration: str | None = None
    coinft_frame_timeout_s: float = DEFAULT_FRAME_TIMEOUT_S
    wrench_stale_after_s: float = DEFAULT_WRENCH_STALE_AFTER_S

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise ValueError(f"source must be one of {SOURCES}, got {self.source!r}")
        if self.source == "replay" and not self.session:
            raise ValueError("source=replay needs session=<folder of a raw UMI-FT session> (see `umift convert --help` for the layout)")
        if self.source == "live" and not self.coinft_port:
            raise ValueError("source=live needs coinft_port=<serial port of the CoinFT Teensy, e.g. /dev/ttyACM0>")
        if not self.replay_speed > 0:
            raise ValueError(f"replay_speed must be positive, got {self.replay_speed}")
        if self.fps <= 0 or self.image_height <= 0 or self.image_width <= 0:
            raise ValueError("fps, image_height and image_width must be positive")
        if not self.coinft_frame_timeout_s > 0:
            raise ValueError(
                f"coinft_frame_timeout_s must be positive (seconds of CoinFT silence before the recording stops), "
                f"got {self.coinft_frame_timeout_s}"
            )
        if not (math.isfinite(self.wrench_stale_after_s) and self.wrench_stale_after_s > 0):
            raise ValueError(
                f"wrench_stale_after_s must be positive (seconds without a new finger wrench at a frame before the "
                f"recording stops), got {self.wrench_stale_after_s}"
            )


class HandheldDevice:
    """One device connection: a stream source feeding a :class:`FrameAssembler`."""

    def __init__(self, settings: HandheldSourceSettings) -> None:
        self.settings = settings
        self.assembler = FrameAssembler(AssemblerConfig(fps=float(settings.fps)).with_stale_after("wrench", settings.wrench_stale_after_s))
        self._source = None
        self._lock = threading.Lock()
        self.last_frame: HandheldFrame | None = None
        self.connected = False

    def connect(self) -> None:
        """Open the source and wait until every stream has data (at most 2 s)."""
        if self.connected:
            return
        if self.settings.source == "replay":
            from lerobot_umift.recording.replay import ReplaySource
            from lerobot_umift.recording.session import read_session

            session = read_session(self.settings.session)
            self._source = ReplaySource(session, self.assembler, speed=self.settings.replay_speed)
        else:
            from lerobot_umift.recording.live import LiveSource

            self._source = LiveSource(self.settings, self.assembler)
        self._source.start()
        # Live: the CoinFT tare at rest (1000 samples, about 2.8 s) comes before the first wrench.
        wait_s = 2.0 if self.settings.source == "replay" else 10.0
        deadline = time.monotonic() + wait_s
        while any(stream.last_time_s is None for stream in self.assembler.streams.values()):
            if self._source.error is not None:
                self._source.stop()
                raise StreamDropout(f"the {self.settings.source} source failed while connecting: {self._source.error}")
            if time.monotonic() > deadline:
                missing = [name for name, stream in self.assembler.streams.items() if stream.last_time_s is None]
                self._source.stop()
                raise StreamDropout(
                    f"no data on {', '.join(missing)} within {wait_s:g} s of connecting: check the device and its session/ports"
                    + (" (width needs width_calibration=<ArUco calibration JSON> or phone 'width' events)" if "width" in missing else "")
                )
            time.sleep(0.005)
        # One frame period of wrench history so the first block is full.
        time.sleep(1.0 / self.settings.fps / self.settings.replay_speed)
        self.connected = True

    def disconnect(self) -> None:
        """Stop the source."""
        if self._source is not None:
            self._source.stop()
        self.connected = False

    def now(self) -> float:
        """The device clock (replay clock or laptop time)."""
        return self._source.now()

    def capture(self) -> HandheldFrame:
        """Assemble the frame at the current device time (resized to the configured image size)."""
        if not self.connected:
            raise RuntimeError("HandheldDevice.capture() before connect()")
        if self._source.error is not None:
            raise StreamDropout(f"the {self.settings.source} source failed: {self._source.error}")
        with self._lock:
            clock_s = self.now()
            try:
                self._source.catch_up(clock_s)
            except Exception as error:  # a sensor failure, reported as the dropout it is
                raise StreamDropout(f"the {self.settings.source} source failed: {error}") from error
            frame = self.assembler.assemble(clock_s)
            frame.rgb, frame.depth_m = resize_rgbd(frame.rgb, frame.depth_m, self.settings.image_height, self.settings.image_width)
            self.last_frame = frame
            return frame


_DEVICES: dict[HandheldSourceSettings, tuple[HandheldDevice, int]] = {}
_DEVICES_LOCK = threading.Lock()


def acquire_device(settings: HandheldSourceSettings) -> HandheldDevice:
    """The shared device for ``settings`` (created on first use); pair with :func:`release_device`."""
    with _DEVICES_LOCK:
        device, users = _DEVICES.get(settings, (None, 0))
        if device is None:
            device = HandheldDevice(settings)
        _DEVICES[settings] = (device, users + 1)
        return device


def release_device(settings: HandheldSourceSettings) -> None:
    """Drop one user; the last one disconnects the device."""
    with _DEVICES_LOCK:
        device, users = _DEVICES.get(settings, (None, 0))
        if device is None:
            return
        if users <= 1:
            device.disconnect()
            del _DEVICES[settings]
        else:
            _DEVICES[settings] = (device, users - 1)
