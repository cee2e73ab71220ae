"""The handheld UMI-FT as one shared connection: streams in, assembled frames out.

``lerobot-record`` builds a robot and a teleoperator from two configs; both are the same
physical device, so they share one :class:`HandheldDevice` from :func:`acquire_device`
(reference counted; both sides must give the same settings, else it refuses). The robot's ``get_observation`` assembles a frame;
the teleoperator's ``get_action`` reads the pose and width of that same frame.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass, fields

from lerobot_umift.recording.assembler import (
    DEFAULT_PHONE_STALE_AFTER_S,
    DEFAULT_WRENCH_STALE_AFTER_S,
    PHONE_STREAM_NAMES,
    AssemblerConfig,
    FrameAssembler,
    HandheldFrame,
    StreamDropout,
    resize_rgbd,
)
from lerobot_umift.sensors.coinft.reader import DEFAULT_FRAME_TIMEOUT_S
from lerobot_umift.sensors.iphone.clock import PhoneClockError, check_phone_clock_skew

logger = logging.getLogger(__name__)

SOURCES = ("replay", "live")

PHONE_STREAMS = ("rgb", "depth", "pose")
"""The streams stamped by the phone's clock (``phone_clock_offset_s`` moves them onto the laptop's)."""

def check_phone_clock(stream: str, stamp_s: float, arrival_s: float, settings: HandheldSourceSettings) -> None:
    """Raise :class:`PhoneClockError` if a phone sample's (offset-corrected) stamp is far from its arrival time,
    naming the offset flag of both sides of lerobot-record."""
    check_phone_clock_skew(
        stream, stamp_s, arrival_s, settings.phone_clock_offset_s,
        ("--robot.phone_clock_offset_s", "--teleop.phone_clock_offset_s"),
    )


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
        phone_stale_after_s: a frame whose newest rgb, depth, pose or width sample is older than this stops
            the recording as a phone dropout (0.5 s: 15 messages at 30 Hz). Raise it on a Wi-Fi link that
            pauses longer, or a laptop too loaded to receive in time.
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
    phone_stale_after_s: float = DEFAULT_PHONE_STALE_AFTER_S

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
        if not (math.isfinite(self.phone_stale_after_s) and self.phone_stale_after_s > 0):
            raise ValueError(
                f"phone_stale_after_s must be positive (seconds without a new phone image, depth, pose or width at a "
                f"frame before the recording stops), got {self.phone_stale_after_s}"
            )


def stale_limit_hint(stream: str | None) -> str:
    """What raises a silent stream's limit, for a dropout message (empty where no limit applies)."""
    if stream == "wrench":
        flag = "wrench_stale_after_s (with coinft_frame_timeout_s)"
    elif stream in PHONE_STREAM_NAMES:
        flag = "phone_stale_after_s"
    else:
        return ""
    return f"; if the link or the laptop only paused, raise the limit with --robot.{flag} and the same --teleop. flag"


class HandheldDevice:
    """One device connection: a stream source feeding a :class:`FrameAssembler`."""

    def __init__(self, settings: HandheldSourceSettings) -> None:
        self.settings = settings
        config = AssemblerConfig(fps=float(settings.fps)).with_stale_after("wrench", settings.wrench_stale_after_s)
        self.assembler = FrameAssembler(config.with_stale_after(PHONE_STREAM_NAMES, settings.phone_stale_after_s))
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
        unseen_phone_streams = set(PHONE_STREAMS) if self.settings.source == "live" else set()
        while True:
            # Where the live path first sees the phone's stamps: a clock offset shows here, before it
            # reads as a dropout ("silent for 1.00 s") or a missing stream at the first frame.
            for name in sorted(unseen_phone_streams):
                stamp_s = self.assembler.streams[name].last_time_s
                if stamp_s is not None:
                    unseen_phone_streams.discard(name)
                    try:
                        check_phone_clock(name, stamp_s, self.now(), self.settings)
                    except PhoneClockError:
                        self._source.stop()
                        raise
            if all(stream.last_time_s is not None for stream in self.assembler.streams.values()):
                break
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
            try:
                frame = self.assembler.assemble(clock_s)
            except StreamDropout as dropout:
                raise StreamDropout(f"{dropout}{stale_limit_hint(dropout.stream)}", stream=dropout.stream) from dropout
            self._warn_of_lost_samples(frame)
            frame.rgb, frame.depth_m = resize_rgbd(frame.rgb, frame.depth_m, self.settings.image_height, self.settings.image_width)
            self.last_frame = frame
            return frame


    def _warn_of_lost_samples(self, frame: HandheldFrame) -> None:
        """Say when force samples of the stream went into no frame (the dataset card's "lossless" then does not hold)."""
        period_s = 1.0 / self.settings.fps
        if frame.block_overflow:
            logger.warning(
                "%d CoinFT samples dropped at the frame t=%.3f s: it came %.3f s after the previous frame, more than the "
                "%d-row wrench block holds (two frame periods, %.2f s). The record loop ran late (see LeRobot's 'Record "
                "loop is running slower' warning): free the machine's CPU or lower --dataset.fps; %d dropped so far",
                frame.block_overflow, frame.time_s, frame.since_previous_s, self.assembler.config.block_rows, 2 * period_s,
                self.assembler.block_overflow,
            )
        if frame.skipped_samples:
            logger.warning(
                "%d CoinFT samples fall in no frame: %.2f s passed between the frames at t=%.3f s and t=%.3f s (more than "
                "three frame periods), so the block restarted one period back. Expected once between episodes while "
                "lerobot-record saves one; inside an episode the record loop stalled and these samples are lost",
                frame.skipped_samples, frame.since_previous_s, frame.time_s - frame.since_previous_s, frame.time_s,
            )


_DEVICES: dict[HandheldSourceSettings, tuple[HandheldDevice, int, str]] = {}
_DEVICES_LOCK = threading.Lock()


def _differing_fields(held: HandheldSourceSettings, asked: HandheldSourceSettings) -> list[str]:
    return [f.name for f in fields(HandheldSourceSettings) if getattr(held, f.name) != getattr(asked, f.name)]


def acquire_device(settings: HandheldSourceSettings, side: str = "device") -> HandheldDevice:
    """The shared device for ``settings`` (created on first use); pair with :func:`release_device`.

    ``side`` (``robot`` or ``teleop``) names the flags in the error. There is one physical device: a
    second set of settings while one is held is refused, because a second device would never be
    captured by the robot side and every action would freeze at its first frame.
    """
    with _DEVICES_LOCK:
        held = next(iter(_DEVICES.items()), None)
        if held is not None and held[0] != settings:
            held_settings, (_, _, held_side) = held
            differing = ", ".join(
                f"--{held_side}.{name}={getattr(held_settings, name)!r} vs --{side}.{name}={getattr(settings, name)!r}"
                for name in _differing_fields(held_settings, settings)
            )
            raise ValueError(
                f"the robot and the teleoperator are one UMI-FT device but their settings differ: {differing}. "
                "Give --teleop.* the same values as --robot.* (every device flag, on both sides)"
            )
        device, users, first_side = _DEVICES.get(settings, (None, 0, side))
        if device is None:
            device = HandheldDevice(settings)
        _DEVICES[settings] = (device, users + 1, first_side)
        return device


def release_device(settings: HandheldSourceSettings) -> None:
    """Drop one user; the last one disconnects the device."""
    with _DEVICES_LOCK:
        device, users, side = _DEVICES.get(settings, (None, 0, ""))
        if device is None:
            return
        if users <= 1:
            device.disconnect()
            del _DEVICES[settings]
        else:
            _DEVICES[settings] = (device, users - 1, side)
