"""The live device source: the CoinFT reader and the phone receiver feeding a :class:`FrameAssembler`.

Everything lands on the laptop's wall clock (``time.time``): the CoinFT reader stamps each sample
with its wall-clock anchor, the phone's timestamps are moved by ``phone_clock_offset_s``. Widths
come from the ArUco finger tags in each RGB frame (with a calibration file) or from ``width``
events sent by the phone side. Same interface as :class:`ReplaySource`: start, stop, now, catch_up, error.
"""

from __future__ import annotations

import logging
import threading
import time

import numpy as np

from lerobot_umift.background import BackgroundLoop
from lerobot_umift.recording.assembler import FrameAssembler

logger = logging.getLogger(__name__)


class LiveSource:
    """Streams of the real device (``source=live``)."""

    def __init__(self, settings, assembler: FrameAssembler, coinft_config=None, poll_s: float = 0.005) -> None:
        from lerobot_umift.sensors.coinft.reader import CoinFTReader, CoinFTReaderConfig
        from lerobot_umift.sensors.iphone import PhoneReceiver, PhoneReceiverConfig

        self.settings = settings
        self.assembler = assembler
        self.poll_s = poll_s
        config = coinft_config or CoinFTReaderConfig(
            port=settings.coinft_port,
            left_calibration=settings.left_calibration,
            right_calibration=settings.right_calibration,
            frame_timeout_s=settings.coinft_frame_timeout_s,
        )
        self.reader = CoinFTReader(config)
        if set(self.reader.calibrations) != {"left", "right"}:
            raise ValueError(
                "source=live needs left_calibration and right_calibration (CoinFT calibration files, see `umift coinft calibrate`): "
                "without them the wrenches are unknown"
            )
        width_from_rgb = None
        if settings.width_calibration:
            from lerobot_umift.sensors.aruco import ArucoWidthEstimator, WidthCalibration

            width_from_rgb = ArucoWidthEstimator(calibration=WidthCalibration.load(settings.width_calibration)).width_m
        self.receiver = PhoneReceiver(
            PhoneReceiverConfig(
                host=settings.phone_host,
                port=settings.phone_port,
                token=settings.phone_token,
                phone_clock_offset_s=settings.phone_clock_offset_s,
            ),
            assembler.streams,
            width_from_rgb=width_from_rgb,
        )
        self._drain_lock = threading.Lock()  # the pump thread and catch_up() both drain the reader
        self._pump_loop = BackgroundLoop(self._pump, name="umift-live-wrench")
        self.error: BaseException | None = None
        self.wrench_samples = 0

    def now(self) -> float:
        """The laptop wall clock, which every stream is stamped on."""
        return time.time()

    def start(self) -> None:
        """Open the CoinFT port, start listening for the phone, and pump wrenches in the background."""
        self.receiver.start()
        try:
            self.reader.start()
        except BaseException:
            self.receiver.stop()
            raise
        self._pump_loop.start()

    def stop(self) -> None:
        """Stop everything (safe to call twice)."""
        self._pump_loop.stop()
        self.reader.stop()
        self.receiver.stop()

    @property
    def running(self) -> bool:
        """Whether the wrench pump is alive."""
        return self._pump_loop.running

    def catch_up(self, clock_s: float) -> None:
        """Move every wrench the CoinFT reader has already parsed into the stream, before a frame.

        ``clock_s`` is unused: live samples are due when they arrive. A frame then finds the
        wrench stream stale only when the sensor is silent, never because the pump thread was
        not scheduled in time. The phone's streams arrive through the receiver's own thread.
        """
        del clock_s
        self._drain()

    def _drain(self) -> None:
        with self._drain_lock:
            samples = self.reader.read_new()
            if len(samples):
                wrenches = np.concatenate([samples.wrench_of("left"), samples.wrench_of("right")], axis=1).astype(np.float32)
                valid = np.all(np.isfinite(wrenches), axis=1)  # NaN while the tare at rest is measured
                self.assembler.streams["wrench"].extend(samples.t_wall_s[valid], wrenches[valid])
                self.wrench_samples += int(valid.sum())

    def _pump(self) -> None:
        try:
            while not self._pump_loop.stop_requested.is_set():
                self._drain()
                self._pump_loop.stop_requested.wait(self.poll_s)
        except BaseException as error:  # the recorder reads it and ends the episode
            self.error = error
