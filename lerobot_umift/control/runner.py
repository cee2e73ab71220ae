"""Run a :class:`ComplianceLoop` for a policy: in lockstep with a simulator, or in its own thread.

The policy hands targets over at its own rate (:meth:`ControlRunner.submit`); the loop holds the
last ones until new ones arrive. ``lockstep`` advances a simulated backend by exactly one policy
period per :meth:`ControlRunner.advance` (deterministic, as fast as the CPU allows). ``thread``
runs the 500 Hz loop in the background, paced by the backend itself (the real arm's rate
limiter) or, with ``pace_wall_clock``, by a :class:`RateLimiter` on top of a simulated backend.
A safety stop or an exception in the loop stops motion (``backend.hold()``) and is re-raised to
the caller at its next call: never silent.
"""

from __future__ import annotations

import logging
import threading

from lerobot_umift.background import BackgroundLoop
from lerobot_umift.control.loop import ComplianceLoop, TickReport
from lerobot_umift.control.rate import RateLimiter
from lerobot_umift.control.safety import SafetyThresholdExceeded
from lerobot_umift.control.targets import ControlTargets, blend_targets

logger = logging.getLogger(__name__)

MODES = ("lockstep", "thread")


class ControlRunner:
    """Owns the loop's execution; thread-safe :meth:`submit` and :meth:`latest`."""

    def __init__(self, loop: ComplianceLoop, mode: str = "lockstep", pace_wall_clock: bool = False, ramp_update_ticks: int = 1) -> None:
        """``ramp_update_ticks``: a ramped target advances every this many ticks (5 -> 100 Hz, as smooth, cheaper)."""
        if ramp_update_ticks < 1:
            raise ValueError(f"ramp_update_ticks must be >= 1, got {ramp_update_ticks}")
        self.ramp_update_ticks = ramp_update_ticks
        if mode not in MODES:
            raise ValueError(f"ControlRunner mode must be one of {MODES}, got {mode!r}")
        self.loop = loop
        self.mode = mode
        self.rate = RateLimiter(loop.config.admittance.dt_s) if pace_wall_clock else None
        # A backend whose wait only sleeps (the real arm's rate limiter) waits outside the tick lock, so a
        # reader of its state is not held for the sleep; a simulator's wait steps the physics, inside it.
        self._waits_by_sleeping = bool(getattr(loop.backend, "waits_by_sleeping", False))
        self._lock = threading.Lock()
        # Held for each tick's work (and its wait, unless the backend waits by sleeping): a reader of the
        # backend's state (a simulated camera rendering the same physics data) takes it to see a consistent
        # snapshot.
        self.tick_lock = threading.RLock()
        self._pending: tuple[ControlTargets, int] | None = None
        self._ramp: tuple[ControlTargets, ControlTargets, int, int] | None = None
        self._latest: TickReport | None = None
        self._thread_loop = BackgroundLoop(self._run, name="umift-control-500hz")
        self.error: BaseException | None = None

    def start(self) -> None:
        """Start the loop at the robot's current pose (and the thread, in ``thread`` mode).

        Targets submitted before, and a ramp under way, are dropped: the loop holds the current pose
        until the next :meth:`submit`. A safety stop stays latched (see :meth:`clear_stop`).
        """
        self._forget_targets()
        self.loop.start()
        self.error = None
        if self.mode == "thread":
            self._thread_loop.start()

    def submit(self, targets: ControlTargets, ramp_s: float = 0.0) -> None:
        """New targets from the next tick on; raises if the loop has stopped on a safety event or error.

        With ``ramp_s`` the targets move from the current ones to the new ones over that time
        (typically one policy period) instead of jumping, the reference, stiffness and spring force
        as one pair (:func:`~lerobot_umift.control.targets.blend_targets`), so a policy step never
        asks the spring for a step change.
        """
        self.raise_if_stopped()
        ticks = max(1, round(ramp_s / self.loop.config.admittance.dt_s)) if ramp_s > 0 else 1
        with self._lock:
            self._pending = (targets, ticks)

    def clear_stop(self) -> None:
        """Re-arm after a safety stop or a loop error: hold the current pose until the next :meth:`submit`."""
        with self.tick_lock:
            self._forget_targets()
            self.loop.clear_stop()
            self.error = None

    def _forget_targets(self) -> None:
        with self._lock:
            self._pending = None
            self._ramp = None
            self._latest = None

    def latest(self) -> TickReport | None:
        """The most recent tick's report."""
        with self._lock:
            return self._latest

    def raise_if_stopped(self) -> None:
        """Re-raise what stopped the loop, if anything did."""
        if self.error is not None:
            raise self.error
        event = self.loop.stopped_by
        if event is not None:
            raise SafetyThresholdExceeded(event)

    def _apply_targets(self) -> None:
        with self._lock:
            pending, self._pending = self._pending, None
        if pending is not None:
            targets, ticks = pending
            start = self.loop.targets if self.loop.targets is not None else targets
            self._ramp = (start, targets, ticks, 0) if ticks > 1 else None
            if ticks <= 1:
                self.loop.set_targets(targets)
        if self._ramp is not None:
            start, targets, ticks, done = self._ramp
            done += 1
            if done % self.ramp_update_ticks and done < ticks:
                self._ramp = (start, targets, ticks, done)
                return
            self.loop.set_targets(targets if done >= ticks else blend_targets(start, targets, done / ticks))
            self._ramp = (start, targets, ticks, done) if done < ticks else None

    def _tick(self) -> TickReport:
        with self.tick_lock:
            self._apply_targets()
            commanded = self.loop.command_tick()
            if not self._waits_by_sleeping:
                report = self.loop.await_next_tick(commanded)
        if self._waits_by_sleeping:
            report = self.loop.await_next_tick(commanded)
        with self._lock:
            self._latest = report
        return report

    def advance(self, duration_s: float) -> TickReport:
        """Lockstep: run ``duration_s`` of ticks now; stops early on a safety event (then raises)."""
        if self.mode != "lockstep":
            raise RuntimeError("advance() is for lockstep mode; in thread mode the loop runs by itself")
        self.raise_if_stopped()
        ticks = max(1, round(duration_s / self.loop.config.admittance.dt_s))
        report = None
        try:
            for _ in range(ticks):
                report = self._tick()
                if report.stopped:
                    break
        except BaseException as error:  # noqa: BLE001 - held, then raised to the caller
            self._fail(error)
            raise
        self.raise_if_stopped()
        return report

    def _fail(self, error: BaseException) -> None:
        """An exception in the loop: remember it for the caller's next call and hold the arm."""
        logger.error("control loop failed (%s); holding the arm", error)
        self.error = error
        try:
            self.loop.backend.hold()
        except Exception:  # the original error is what the caller needs
            logger.exception("hold() failed after a control-loop error")

    def _run(self) -> None:
        try:
            while not self._thread_loop.stop_requested.is_set():
                report = self._tick()
                if self.rate is not None:
                    self.rate.wait()
                if report.stopped:
                    # Keep holding (the loop commands hold every tick while stopped) but slow down.
                    self._thread_loop.stop_requested.wait(0.01)
        except BaseException as error:  # noqa: BLE001 - reported to the caller, never swallowed
            logger.exception("control loop failed")
            self._fail(error)

    def stop(self) -> None:
        """Stop the thread (if any) and hold the arm where it is."""
        self._thread_loop.stop()
        self.loop.backend.hold()
