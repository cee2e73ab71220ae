"""The WSG50 on its own 30 Hz thread, so the 500 Hz control loop never waits on a gripper round trip.

The thread sends the latest commanded finger velocity and reads the width and force each period;
the control loop only swaps numbers under a lock. A gripper error stops the thread and is raised
to the caller at its next read or command: it is never swallowed.
"""

from __future__ import annotations

import logging
import math
import threading
import time

from lerobot_umift.background import BackgroundLoop
from lerobot_umift.hardware.errors import WSG50Error
from lerobot_umift.control.rate import RateLimiter
from lerobot_umift.hardware.wsg50_client import GripperReading, WSG50Client

logger = logging.getLogger(__name__)


class WSG50Gripper:
    """Background I/O for one :class:`WSG50Client`."""

    def __init__(self, client: WSG50Client, rate_hz: float = 30.0, stale_after_s: float = 0.5) -> None:
        if not math.isfinite(rate_hz) or rate_hz <= 0:
            raise ValueError(f"WSG50Gripper rate_hz must be positive, got {rate_hz}")
        if not math.isfinite(stale_after_s) or stale_after_s <= 0:
            raise ValueError(f"WSG50Gripper stale_after_s must be positive, got {stale_after_s}")
        self.client = client
        self.rate_hz = rate_hz
        self.stale_after_s = stale_after_s
        self._lock = threading.Lock()
        # Held from reading the velocity to sending it (thread) and around hold()'s stop, so that a
        # velocity read before hold() is never sent after it: the stop is always the last command.
        self._command_lock = threading.Lock()
        self._velocity_mm_s = 0.0
        self._holding = False
        self._reading: GripperReading | None = None
        self._error: BaseException | None = None
        self._loop = BackgroundLoop(self._run, name="wsg50-30hz")
        self.cycles = 0

    def start(self) -> None:
        """Take a first reading, then start the thread; idempotent."""
        if self._loop.started:
            return
        self._reading = self.client.read(with_speed=False)
        self._loop.start()

    def stop(self) -> None:
        """Stop the thread (the fingers are stopped by the caller through the client)."""
        self._loop.stop()

    def set_velocity(self, opening_speed_mm_s: float) -> None:
        """Latest finger velocity command (positive opens); sent at the next 30 Hz cycle."""
        self._raise_if_failed()
        with self._lock:
            if not self._holding:
                self._velocity_mm_s = float(opening_speed_mm_s)

    def hold(self) -> None:
        """Stop the fingers now, where they are (a grasped part stays grasped), until :meth:`release_hold`.

        The stop goes out from the caller's thread at once (waiting at most for a velocity command
        in flight, which it then follows), not at the next 30 Hz cycle; in script mode it is a zero
        speed, else STOP (0x22). It is sent whenever the socket is open, also after the thread has
        failed (a script-mode speed runs until the fingers block); if that stop fails it is
        logged, and raised unless the thread's own error is already pending for the caller.
        """
        with self._lock:
            self._holding = True
            self._velocity_mm_s = 0.0
        with self._command_lock:
            if not self.client.connected:
                return
            try:
                self.client.set_velocity(0.0)
            except WSG50Error as error:
                logger.error("WSG50 stop on hold failed: %s", error)
                if self._error is None:
                    raise

    def release_hold(self) -> None:
        """Accept velocity commands again after :meth:`hold`."""
        with self._lock:
            self._holding = False

    def latest(self) -> GripperReading:
        """The newest reading; raises the thread's error, or if the reading is stale."""
        self._raise_if_failed()
        with self._lock:
            reading = self._reading
        if reading is None:
            raise WSG50Error("WSG50 has no reading yet: call start() after connecting")
        age = time.monotonic() - reading.time_s
        if self._loop.started and age > self.stale_after_s:
            raise WSG50Error(f"WSG50 reading is {age:.2f} s old (limit {self.stale_after_s} s): the gripper thread is stalled")
        return reading

    def _raise_if_failed(self) -> None:
        if self._error is not None:
            raise WSG50Error(f"WSG50 gripper thread stopped: {self._error}") from self._error

    def _run(self) -> None:
        limiter = RateLimiter(1.0 / self.rate_hz)
        sent_stop = False
        try:
            while not self._loop.stop_requested.is_set():
                limiter.wait()
                reading = self.client.read(with_speed=False)
                with self._command_lock:
                    with self._lock:
                        self._reading = reading
                        velocity = self._velocity_mm_s
                    if velocity != 0.0 or not sent_stop:
                        self.client.set_velocity(velocity, width_mm=reading.width_mm)
                        sent_stop = velocity == 0.0
                self.cycles += 1
        except WSG50Error as error:
            logger.error("WSG50 gripper thread stopped: %s", error)
            self._error = error
