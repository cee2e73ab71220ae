"""Play a raw session into a :class:`FrameAssembler` as if the device were live, in real time or faster."""

from __future__ import annotations

import threading
import time

import numpy as np

from lerobot_umift.background import BackgroundLoop
from lerobot_umift.recording.assembler import FrameAssembler
from lerobot_umift.recording.session import RawSession


class ReplaySource:
    """A thread that feeds each stream's samples once the replay clock passes their timestamps.

    The replay clock is ``session.start_s + speed * (monotonic - started)``. With ``loop`` the
    session repeats, each pass shifted by its duration so times keep increasing.
    """

    def __init__(self, session: RawSession, assembler: FrameAssembler, speed: float = 1.0, loop: bool = True, poll_s: float = 0.002) -> None:
        if not speed > 0:
            raise ValueError(f"replay speed must be positive, got {speed}")
        if not len(session.width_times_s):
            raise ValueError("the session has no gripper width stream: run ArUco width estimation first (umift convert does)")
        self.session = session
        self.assembler = assembler
        self.speed = speed
        self.loop = loop
        self.poll_s = poll_s
        self._streams = {
            "rgb": (session.rgb_times_s, session.rgb),
            "depth": (session.depth_times_s, session.depth_m),
            "pose": (session.pose_times_s, session.world_T_camera),
            "width": (session.width_times_s, session.width_m),
            "wrench": (session.wrench_times_s, np.concatenate([session.wrench_left, session.wrench_right], axis=1).astype(np.float32)),
        }
        self._cursor = {name: 0 for name in self._streams}
        self._pass = 0
        self._started: float | None = None
        self._push_lock = threading.Lock()  # the feeder thread and catch_up() both push
        self._feeder = BackgroundLoop(self._run, name="umift-replay")
        self.pushed = {name: 0 for name in self._streams}
        self.error: BaseException | None = None

    @property
    def duration_s(self) -> float:
        """Length of one pass (a small gap is added before looping)."""
        return self.session.end_s - self.session.start_s + 0.1

    def now(self) -> float:
        """The replay clock."""
        if self._started is None:
            raise RuntimeError("ReplaySource.now() before start()")
        return self.session.start_s + self.speed * (time.monotonic() - self._started)

    def start(self) -> None:
        """Start feeding in the background."""
        self._started = time.monotonic()
        self._feeder.start()

    def stop(self) -> None:
        """Stop feeding and join the thread."""
        self._feeder.stop()

    @property
    def running(self) -> bool:
        """Whether the feeding thread is alive."""
        return self._feeder.running

    def push_until(self, clock_s: float) -> bool:
        """Push every sample with time <= ``clock_s``; returns False once a non-looping replay is exhausted."""
        with self._push_lock:
            exhausted = True
            while True:
                shift = self._pass * self.duration_s
                for name, (times, values) in self._streams.items():
                    start = self._cursor[name]
                    stop = int(np.searchsorted(times, clock_s - shift, side="right"))
                    if stop > start:
                        self.assembler.streams[name].extend(times[start:stop] + shift, values[start:stop])
                        self.pushed[name] += stop - start
                        self._cursor[name] = stop
                    if self._cursor[name] < len(times):
                        exhausted = False
                if not (self.loop and exhausted):
                    return not exhausted
                self._pass += 1
                self._cursor = {name: 0 for name in self._streams}
                exhausted = True

    def catch_up(self, clock_s: float) -> None:
        """Push what is due by ``clock_s`` now, before a frame at ``clock_s`` is assembled.

        The recorded samples all exist already, so a frame must never find a stream stale
        only because the feeder thread was not scheduled in time (a loaded CPU).
        """
        self.push_until(clock_s)

    def _run(self) -> None:
        try:
            while not self._feeder.stop_requested.is_set():
                if not self.push_until(self.now()):
                    return
                self._feeder.stop_requested.wait(self.poll_s)
        except BaseException as error:  # reported to the reader of this source
            self.error = error
