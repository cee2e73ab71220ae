"""One daemon thread with a stop flag: what every driver's background loop is built on.

The drivers (CoinFT reader, replay and live sources, WSG50 30 Hz loop, 500 Hz control
runner) each run one loop in a thread until asked to stop. :class:`BackgroundLoop` owns
that thread and its flag; the driver keeps what it does around them (opening a port before
``start``, sending a stop command between :meth:`BackgroundLoop.request_stop` and
:meth:`BackgroundLoop.join`).
"""

from __future__ import annotations

import threading
from collections.abc import Callable


class BackgroundLoop:
    """Runs ``target`` in a daemon thread named ``name``; ``target`` polls :attr:`stop_requested`.

    ``target`` is the whole loop (``while not loop.stop_requested.is_set(): ...``); it may
    also wait on the flag (``loop.stop_requested.wait(0.01)``) to sleep until a stop.
    A loop can be started again after it has stopped.
    """

    def __init__(self, target: Callable[[], None], name: str, join_timeout_s: float = 2.0) -> None:
        if not name:
            raise ValueError("BackgroundLoop needs a thread name (it shows in tracebacks and py-spy)")
        if not join_timeout_s > 0:
            raise ValueError(f"BackgroundLoop join_timeout_s must be positive, got {join_timeout_s}")
        self.target = target
        self.name = name
        self.join_timeout_s = join_timeout_s
        self.stop_requested = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def started(self) -> bool:
        """Whether :meth:`start` ran and no :meth:`join` has followed (the thread may have ended)."""
        return self._thread is not None

    @property
    def running(self) -> bool:
        """Whether the thread is alive."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def is_current_thread(self) -> bool:
        """Whether the caller runs inside this loop's thread (where it must not wait on the loop)."""
        return self._thread is not None and self._thread is threading.current_thread()

    def start(self) -> None:
        """Clear the flag and start a fresh thread; raises if one is still running."""
        if self.running:
            raise RuntimeError(f"{self.name} is already running: stop() it before starting it again")
        self.stop_requested.clear()
        self._thread = threading.Thread(target=self.target, name=self.name, daemon=True)
        self._thread.start()

    def request_stop(self) -> None:
        """Raise the flag; the loop ends at its next check."""
        self.stop_requested.set()

    def join(self) -> None:
        """Wait up to ``join_timeout_s`` for the thread (unless called from it) and forget it."""
        thread, self._thread = self._thread, None
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=self.join_timeout_s)

    def stop(self) -> None:
        """:meth:`request_stop`, then :meth:`join`; safe to call twice or before :meth:`start`."""
        self.request_stop()
        self.join()
