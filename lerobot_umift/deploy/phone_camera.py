"""The iPhone on the deployed arm as the wrist camera: the latest RGB and depth from the phone receiver."""

from __future__ import annotations

import time

import numpy as np

from lerobot_umift.recording.assembler import DEFAULT_PHONE_STALE_AFTER_S, resize_rgbd
from lerobot_umift.recording.streams import TimedStream
from lerobot_umift.sensors.iphone.clock import check_phone_clock_skew

CAMERA_STREAMS = ("rgb", "depth")
"""What the policy reads of the phone."""


class CameraStale(RuntimeError):
    """The phone stopped sending frames."""


class PhoneWristCamera:
    """Listens for the phone app (socket.io, see :mod:`lerobot_umift.sensors.iphone`) and serves its newest frames.

    Args:
        receiver_config: the phone receiver's :class:`PhoneReceiverConfig` (address, token, clock offset).
        image_height, image_width: the size frames are served at.
        stale_after_s: a read whose newest RGB or depth frame is older than this raises :class:`CameraStale`.
    """

    def __init__(self, receiver_config, image_height: int, image_width: int, stale_after_s: float = DEFAULT_PHONE_STALE_AFTER_S) -> None:
        from lerobot_umift.sensors.iphone import PhoneReceiver

        self.streams = {name: TimedStream(name, retention_s=1.0) for name in ("rgb", "depth", "pose", "width")}
        self.receiver = PhoneReceiver(receiver_config, self.streams)
        self.size = (image_width, image_height)
        self.stale_after_s = stale_after_s

    def start(self, wait_s: float = 10.0) -> None:
        """Start listening and wait for the first RGB and depth frames.

        Raises :class:`~lerobot_umift.sensors.iphone.clock.PhoneClockError` where a first frame's stamp is
        far from the laptop clock (an unsynchronised phone, which would otherwise read as a stale stream).
        """
        self.receiver.start()
        deadline = time.monotonic() + wait_s
        unseen = set(CAMERA_STREAMS)
        try:
            while unseen:
                for name in sorted(unseen):
                    stamp_s = self.streams[name].last_time_s
                    if stamp_s is not None:
                        unseen.discard(name)
                        offset_s = self.receiver.config.phone_clock_offset_s
                        check_phone_clock_skew(name, stamp_s, time.time(), offset_s, ("--robot.phone_clock_offset_s",))
                if unseen and time.monotonic() > deadline:
                    raise CameraStale(f"no RGB-D frame from the phone within {wait_s:.0f} s: is the app streaming to {self.receiver.url}?")
                time.sleep(0.01)
        except BaseException:
            self.receiver.stop()
            raise

    def stop(self) -> None:
        """Stop listening."""
        self.receiver.stop()

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        """(rgb uint8 (H, W, 3), depth metres (H, W)) at the configured size; raises when the phone went quiet."""
        now = time.time()
        frames = []
        for name in CAMERA_STREAMS:
            sample = self.streams[name].latest_at_or_before(now + 1.0)
            if sample is None or now - sample[0] > self.stale_after_s:
                raise CameraStale(
                    f"the phone's {name} stream is older than {self.stale_after_s:g} s: check the app and Wi-Fi (on a link "
                    f"that pauses longer, --robot.phone_stale_after_s raises the limit: the policy then acts on older images)"
                )
            frames.append(np.asarray(sample[1]))
        rgb, depth = resize_rgbd(frames[0], frames[1], self.size[1], self.size[0])
        return rgb.astype(np.uint8), depth.astype(np.float32)
