"""Live receiver for the phone's streams: a socket.io server the iPhone app connects to (SPEC 3).

The server (python-socketio on aiohttp) runs its own event loop in a background thread and pushes
every decoded sample into timestamped streams (a :class:`FrameAssembler`'s ``rgb``, ``depth``,
``pose`` and, with an ArUco estimator, ``width``), on the laptop clock:
``laptop time = phone timestamp + phone_clock_offset_s`` (arrival time when a message carries none).

Security (issue 6): it binds 127.0.0.1 unless told otherwise; bound to any other interface it
refuses to start without a shared token, and with a token it rejects every client that does not
present it (socket.io ``auth={"token": ...}``, a ``token`` query parameter, or an
``X-UMIFT-Token`` header). Payloads are only decoded as data (see ``messages``); malformed or
oversized messages are dropped and counted, never raised into the recorder.
"""

from __future__ import annotations

import asyncio
import hmac
import ipaddress
import logging
import threading
import time
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from urllib.parse import parse_qs

import numpy as np

from lerobot_umift.sensors.iphone.messages import MessageError, MessageLimits, decode_depth, decode_pose, decode_rgb, decode_width

logger = logging.getLogger(__name__)

EVENTS = ("rgb", "depth", "pose", "width")


class PhoneReceiverError(RuntimeError):
    """The receiver could not start (port in use, bad bind address)."""


def is_loopback(host: str) -> bool:
    """Whether ``host`` names only this machine."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


@dataclass(frozen=True)
class PhoneReceiverConfig:
    """Where and how the receiver listens.

    Args:
        host: bind address; 127.0.0.1 by default (issue 6 Security). Any other address needs ``token``.
        port: TCP port (0 picks a free one; see :attr:`PhoneReceiver.port`).
        token: shared secret every client must present; required off loopback.
        phone_clock_offset_s: added to the phone's timestamps to put them on the laptop clock.
        limits: payload sizes and shapes accepted.
        start_timeout_s: how long :meth:`PhoneReceiver.start` waits for the socket to listen.
    """

    host: str = "127.0.0.1"
    port: int = 5555
    token: str | None = None
    phone_clock_offset_s: float = 0.0
    limits: MessageLimits = field(default_factory=MessageLimits)
    start_timeout_s: float = 5.0

    def __post_init__(self) -> None:
        if not 0 <= self.port <= 65535:
            raise ValueError(f"PhoneReceiverConfig.port must lie in 0..65535, got {self.port}")
        if not is_loopback(self.host) and not self.token:
            raise ValueError(
                f"PhoneReceiverConfig.token is required to listen on {self.host!r} (not loopback): set a shared token "
                "in the app and here, or keep host=127.0.0.1 and forward the port (e.g. over USB)"
            )
        if self.token is not None and len(self.token) < 8:
            raise ValueError("PhoneReceiverConfig.token must be at least 8 characters")
        if not np.isfinite(self.phone_clock_offset_s):
            raise ValueError("PhoneReceiverConfig.phone_clock_offset_s must be finite")


@dataclass
class ReceiverStats:
    """Counters, for logs and tests."""

    accepted: Counter = field(default_factory=Counter)  # samples pushed, by event
    dropped: Counter = field(default_factory=Counter)  # by reason: malformed_<event>, oversized_<event>, unknown_event, out_of_order
    connections: int = 0
    rejected_connections: int = 0
    last_error: str | None = None


class PhoneReceiver:
    """A socket.io server feeding ``streams`` (name -> object with ``append(time_s, value)``).

    ``width_from_rgb``: optional callable rgb -> width (m) or None (e.g. an ArUco estimator's
    ``width_m``); each width it returns is pushed to ``streams["width"]`` at the frame's time.
    """

    def __init__(
        self,
        config: PhoneReceiverConfig,
        streams: Mapping,
        width_from_rgb: Callable[[np.ndarray], float | None] | None = None,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.config = config
        self.streams = streams
        self.width_from_rgb = width_from_rgb
        self.clock = clock
        self.stats = ReceiverStats()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._runner = None
        self._ready = threading.Event()
        self._start_error: BaseException | None = None
        self.port: int | None = None
        self._decoders = {"rgb": decode_rgb, "depth": decode_depth, "pose": decode_pose, "width": decode_width}

    # ---- lifecycle ----
    def start(self) -> PhoneReceiver:
        """Listen in a background thread; returns once the socket is bound (raises if it cannot be)."""
        if self._thread is not None:
            return self
        self._ready.clear()
        self._start_error = None  # a retry after a failed start must not report the old failure
        self._thread = threading.Thread(target=self._serve, name="umift-phone-receiver", daemon=True)
        self._thread.start()
        if not self._ready.wait(self.config.start_timeout_s):
            raise PhoneReceiverError(f"phone receiver did not start listening within {self.config.start_timeout_s} s")
        if self._start_error is not None:
            self._thread = None
            raise PhoneReceiverError(
                f"phone receiver cannot listen on {self.config.host}:{self.config.port}: {self._start_error} "
                "(is another recorder running? pick another --phone_port)"
            ) from self._start_error
        return self

    def stop(self) -> None:
        """Close every connection and the server."""
        if self._thread is None or self._loop is None:
            return
        future = asyncio.run_coroutine_threadsafe(self._shutdown(), self._loop)
        try:
            future.result(timeout=5.0)
        except Exception as error:  # shutting down: report, do not raise
            logger.warning("phone receiver shutdown: %s", error)
        self._thread.join(timeout=5.0)
        self._thread = None

    def __enter__(self) -> PhoneReceiver:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def url(self) -> str:
        """The URL a client connects to."""
        return f"http://{self.config.host}:{self.port}"

    # ---- server ----
    def _serve(self) -> None:
        import socketio
        from aiohttp import web

        loop = asyncio.new_event_loop()
        self._loop = loop
        asyncio.set_event_loop(loop)
        limits = self.config.limits
        # engine.io closes a connection whose single message exceeds this; keep it above our own limit
        # so that ordinary oversized messages are counted and dropped by us rather than disconnecting.
        server = socketio.AsyncServer(
            async_mode="aiohttp",
            max_http_buffer_size=4 * limits.max_message_bytes,
            logger=False,
            engineio_logger=False,
        )
        self._register(server)
        app = web.Application()
        server.attach(app)
        runner = web.AppRunner(app, access_log=None)
        try:
            loop.run_until_complete(runner.setup())
            site = web.TCPSite(runner, self.config.host, self.config.port)
            loop.run_until_complete(site.start())
            self.port = int(runner.addresses[0][1])
        except BaseException as error:
            self._start_error = error
            self._ready.set()
            loop.run_until_complete(runner.cleanup())
            loop.close()
            return
        self._runner = runner
        self._server = server
        self._ready.set()
        try:
            loop.run_forever()
        finally:
            # engine.io keeps a ping task per client: end them before the loop goes away.
            pending = asyncio.all_tasks(loop)
            for task in pending:
                task.cancel()
            loop.run_until_complete(asyncio.gather(*pending, return_exceptions=True))
            loop.close()

    async def _shutdown(self) -> None:
        try:
            await self._server.shutdown()
        except Exception:  # noqa: BLE001 - best effort: clients may already be gone
            pass
        await self._runner.cleanup()
        asyncio.get_running_loop().call_soon(asyncio.get_running_loop().stop)

    def _authorised(self, environ: dict, auth) -> bool:
        expected = self.config.token
        if expected is None:
            return True
        offered = None
        if isinstance(auth, dict) and isinstance(auth.get("token"), str):
            offered = auth["token"]
        if offered is None:
            offered = environ.get("HTTP_X_UMIFT_TOKEN")
        if offered is None:
            offered = (parse_qs(environ.get("QUERY_STRING", "")).get("token") or [None])[0]
        return isinstance(offered, str) and hmac.compare_digest(offered.encode(), expected.encode())

    def _register(self, server) -> None:
        from socketio.exceptions import ConnectionRefusedError as Refused

        @server.event
        async def connect(sid, environ, auth=None):
            if not self._authorised(environ, auth):
                with self._lock:
                    self.stats.rejected_connections += 1
                logger.warning("phone receiver: rejected a client without the shared token (%s)", environ.get("REMOTE_ADDR"))
                raise Refused("unauthorised: present the shared token")
            with self._lock:
                self.stats.connections += 1

        for event in EVENTS:
            server.on(event, self._handler(event))

        @server.on("*")
        async def unknown(event, sid, *args):
            self._drop("unknown_event", f"unknown event {str(event)[:40]!r}")

    def _handler(self, event: str):
        async def handle(sid, payload=None, *extra):
            self.handle(event, payload)

        return handle

    # ---- decoding (also usable without the server) ----
    def handle(self, event: str, payload) -> bool:
        """Decode one ``event`` payload and push it; False (and counted) when it is dropped."""
        arrival_s = self.clock()
        limits = self.config.limits
        if isinstance(payload, (str, bytes)) and len(payload) > limits.max_message_bytes:
            return self._drop(f"oversized_{event}", f"{event} payload of {len(payload)} bytes")
        try:
            value, stamp = self._decoders[event](payload, limits)
        except MessageError as error:
            return self._drop(f"{error.reason}_{event}", f"{event}: {error}")
        except Exception as error:  # noqa: BLE001 - a decoder bug must not take the recorder down
            return self._drop(f"malformed_{event}", f"{event}: {type(error).__name__}: {error}")
        time_s = arrival_s if stamp is None else stamp + self.config.phone_clock_offset_s
        stream = self.streams[event]
        before = getattr(stream, "out_of_order", 0)
        stream.append(time_s, value)
        if getattr(stream, "out_of_order", 0) != before:
            return self._drop("out_of_order", f"{event} sample at {time_s:.3f} s is older than the previous one")
        with self._lock:
            self.stats.accepted[event] += 1
        if event == "rgb" and self.width_from_rgb is not None and "width" in self.streams:
            width = self.width_from_rgb(value)
            if width is not None:
                self.streams["width"].append(time_s, np.float32(width))
        return True

    def _drop(self, reason: str, detail: str) -> bool:
        with self._lock:
            self.stats.dropped[reason] += 1
            first = self.stats.dropped[reason] == 1
            self.stats.last_error = detail
        if first:
            logger.warning("phone receiver dropped a message (%s); further ones are only counted", detail)
        return False
