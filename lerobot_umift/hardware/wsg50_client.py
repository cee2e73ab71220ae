"""A WSG50 client over the gripper's TCP/IP binary command interface (protocol in :mod:`.wsg50_protocol`).

One socket, one request at a time (a lock), replies matched by command id. Motion commands
(homing, move, grasp, release) are asynchronous on the gripper: it answers ``E_CMD_PENDING`` at
once and sends the final status later; the client tracks such pending motions and resolves their
late replies whenever it reads, so a late "aborted" never passes for the answer to a new command.

Velocity-resolved fingers (:meth:`WSG50Client.set_velocity`), for the 30 Hz grasp-force loop
(SPEC 4). The standard command set has no velocity command, so two modes are offered:

- ``"increment"`` (default, works on any WSG firmware with the standard commands): every call
  stops the running motion (0x22) and issues a position move (0x21) to
  ``width + v * velocity_horizon_s`` at speed ``|v|`` (clamped to the gripper's speed range).
  The horizon is two grasp-loop periods, so the fingers follow ``v`` while commands keep coming
  and stop by themselves within about 67 ms if the host stops sending: a crashed host never drives
  the fingers to the end of the stroke. Fingers closing on an object push with at most the force
  limit (0x32), which the backend sets at connect. Cost: two round trips per call, and the
  gripper's stop/start at every call makes the motion less smooth than a true velocity mode.
- ``"script"``: the velocity command of a "command-and-measure" Lua script running on the
  gripper, as the public wsg50-ros-pkg driver (``cmd_measure.lua``) and UMI-FT's deployment use:
  id 0xB2 takes (unused byte, width float, signed speed float) and every script id (0xB0 measure
  only, 0xB1 position, 0xB2 speed) answers with one measurement (state, width, speed, motor force,
  two finger forces). One round trip per call, smooth motion; the script must be running, else
  the gripper answers ``E_CMD_UNKNOWN`` and this client says to start it.
"""

from __future__ import annotations

import logging
import math
import socket
import threading
import time
from dataclasses import dataclass

from lerobot_umift.hardware import wsg50_protocol as proto
from lerobot_umift.hardware.errors import (
    WSG50ConnectionError,
    WSG50Error,
    WSG50ProtocolError,
    WSG50StatusError,
    WSG50TimeoutError,
)

logger = logging.getLogger(__name__)

VELOCITY_MODES = ("increment", "script")


@dataclass(frozen=True)
class WSG50Config:
    """Connection and limits of one WSG50.

    Args:
        host, port: the gripper's command interface (SPEC 4: TCP port 1000; 192.168.1.20 is the
            factory address the public WSG50 drivers default to).
        timeout_s: longest wait for one reply; a slower gripper raises :class:`WSG50TimeoutError`.
        connect_timeout_s: longest wait for the TCP connection.
        min_width_mm, max_width_mm: stroke (WSG50-110: 0..110 mm).
        min_speed_mm_s, max_speed_mm_s: finger speed range the gripper accepts (WSG50: 5..420 mm/s).
        force_limit_n: grasping force limit set at connect (WSG50: up to 80 N; SPEC/issue 3).
        velocity_mode: ``"increment"`` or ``"script"`` (module docstring says what each does).
        velocity_horizon_s: increment mode: how far ahead in time each move target is (2 x 1/30 s).
        velocity_deadband_mm_s: speeds below this stop the fingers instead of moving them.
        script_speed_id, script_measure_id: command ids of the gripper script (0xB2, 0xB0).
    """

    host: str = "192.168.1.20"
    port: int = 1000
    timeout_s: float = 0.5
    connect_timeout_s: float = 2.0
    min_width_mm: float = 0.0
    max_width_mm: float = 110.0
    min_speed_mm_s: float = 5.0
    max_speed_mm_s: float = 420.0
    force_limit_n: float = 80.0
    velocity_mode: str = "increment"
    velocity_horizon_s: float = 2.0 / 30.0
    velocity_deadband_mm_s: float = 0.5
    script_speed_id: int = proto.SCRIPT_SPEED_ID
    script_measure_id: int = proto.SCRIPT_MEASURE_ID

    def __post_init__(self) -> None:
        if not self.host:
            raise ValueError("WSG50Config.host is empty: set the gripper's IP address (factory default 192.168.1.20)")
        if not 0 < self.port < 65536:
            raise ValueError(f"WSG50Config.port must be 1..65535, got {self.port}")
        for name in ("timeout_s", "connect_timeout_s", "max_width_mm", "min_speed_mm_s", "max_speed_mm_s", "force_limit_n", "velocity_horizon_s"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"WSG50Config.{name} must be a positive finite number, got {value}")
        if not math.isfinite(self.min_width_mm) or not 0 <= self.min_width_mm < self.max_width_mm:
            raise ValueError(f"WSG50Config.min_width_mm must be in [0, max_width_mm={self.max_width_mm}), got {self.min_width_mm}")
        if self.min_speed_mm_s > self.max_speed_mm_s:
            raise ValueError(f"WSG50Config.min_speed_mm_s ({self.min_speed_mm_s}) must not exceed max_speed_mm_s ({self.max_speed_mm_s})")
        if not math.isfinite(self.velocity_deadband_mm_s) or self.velocity_deadband_mm_s < 0:
            raise ValueError(f"WSG50Config.velocity_deadband_mm_s must be >= 0, got {self.velocity_deadband_mm_s}")
        if self.velocity_mode not in VELOCITY_MODES:
            raise ValueError(f"WSG50Config.velocity_mode must be one of {VELOCITY_MODES}, got {self.velocity_mode!r}")
        for name in ("script_speed_id", "script_measure_id"):
            if not 0 <= getattr(self, name) <= 0xFF:
                raise ValueError(f"WSG50Config.{name} must be a one-byte command id, got {getattr(self, name)}")

    @property
    def address(self) -> str:
        """``host:port`` for messages."""
        return f"{self.host}:{self.port}"


@dataclass(frozen=True)
class GripperReading:
    """One state read: width, finger speed, grasp force, the host time it was taken."""

    time_s: float
    width_mm: float
    speed_mm_s: float
    force_n: float


_STATUS_FIXES = {
    proto.Status.E_NOT_INITIALIZED: "the fingers are not referenced (needed once after power-up): home them with "
    "`umift wsg50 home --host {host} --port {port}` (or WSG50Client.homing(), or the web interface)",
    proto.Status.E_ACCESS_DENIED: "the gripper is in a fault or FAST STOP state, or another client holds the interface: "
    "acknowledge the fault (WSG50Client.acknowledge_fault() or the web interface) and retry",
    proto.Status.E_ALREADY_RUNNING: "a motion is still running: stop() it before the next motion command",
    proto.Status.E_RANGE_ERROR: "a value is outside the gripper's range: check the width, speed and force limits",
    proto.Status.E_INVALID_PARAMETER: "a value is outside the gripper's range: check the width, speed and force limits",
    proto.Status.E_CHECKSUM_ERROR: "the gripper saw a checksum mismatch: check that nothing else writes to this socket",
    proto.Status.E_CMD_FORMAT_ERROR: "the payload length does not match the command: the firmware may use another layout",
    proto.Status.E_AXIS_BLOCKED: "the fingers are blocked: clear the obstruction or lower the target width",
    proto.Status.E_CMD_FAILED: "the command failed on the gripper (e.g. no part found while grasping)",
}


class WSG50Client:
    """Speaks the binary protocol to one gripper; thread-safe, one request at a time."""

    def __init__(self, config: WSG50Config | None = None) -> None:
        self.config = config or WSG50Config()
        self._socket: socket.socket | None = None
        self._reader = proto.PacketReader()
        self._lock = threading.RLock()
        self._pending_motion: set[int] = set()
        self.last_motion_status: dict[int, int] = {}
        self.unexpected_replies = 0
        self._moving_by_velocity = False
        self._backlog: list[proto.Packet] = []

    # ---- connection ----------------------------------------------------------------------

    @property
    def connected(self) -> bool:
        """Whether a socket is open."""
        return self._socket is not None

    def connect(self) -> None:
        """Open the TCP connection; idempotent."""
        if self._socket is not None:
            return
        address = self.config.address
        try:
            sock = socket.create_connection((self.config.host, self.config.port), timeout=self.config.connect_timeout_s)
        except ConnectionRefusedError as error:
            raise WSG50ConnectionError(
                f"WSG50 at {address} refused the connection: is the gripper powered, its IP right, and its TCP command "
                f"interface enabled on port {self.config.port} (web interface: Settings > Command Interface)? "
                "It accepts one client at a time: close any other (WSG Commander, a ROS driver)."
            ) from error
        except (TimeoutError, socket.timeout) as error:
            raise WSG50ConnectionError(
                f"WSG50 at {address} did not accept a connection within {self.config.connect_timeout_s} s: "
                "is it on the same network (ping it) and is the address right?"
            ) from error
        except OSError as error:
            raise WSG50ConnectionError(f"cannot connect to WSG50 at {address}: {error}; check the host, port and network") from error
        sock.settimeout(self.config.timeout_s)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._socket = sock
        self._reader = proto.PacketReader()
        self._backlog.clear()
        self._pending_motion.clear()

    def close(self, announce: bool = True) -> None:
        """Announce the disconnect (0x07, so the gripper does not enter its error state) and close; idempotent."""
        with self._lock:
            if self._socket is None:
                return
            if announce:
                try:
                    self._request(proto.CommandId.DISCONNECT)
                except WSG50Error as error:
                    logger.warning("WSG50 at %s: disconnect announcement failed: %s", self.config.address, error)
            self._drop_socket()

    def __enter__(self) -> WSG50Client:
        self.connect()
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def _drop_socket(self) -> None:
        if self._socket is not None:
            try:
                self._socket.close()
            finally:
                self._socket = None
        self._pending_motion.clear()
        self._backlog.clear()
        self._moving_by_velocity = False

    # ---- request / reply -----------------------------------------------------------------

    def _send(self, command_id: int, payload: bytes) -> None:
        if self._socket is None:
            raise WSG50ConnectionError(f"WSG50 at {self.config.address} is not connected: call connect() first")
        try:
            self._socket.sendall(proto.encode_packet(proto.Packet(command_id, payload)))
        except OSError as error:
            self._drop_socket()
            raise WSG50ConnectionError(f"WSG50 at {self.config.address}: sending 0x{command_id:02X} failed ({error}); reconnect") from error

    def _read_packet(self, waiting_for: int, deadline: float) -> proto.Packet:
        """Next packet from the socket; raises on timeout, disconnect or a corrupt reply."""
        while not self._backlog:
            if self._socket is None:
                raise WSG50ConnectionError(f"WSG50 at {self.config.address} is not connected: call connect() first")
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise WSG50TimeoutError(
                    f"WSG50 at {self.config.address} did not answer command 0x{waiting_for:02X} within {self.config.timeout_s} s: "
                    "is the gripper busy with another client, or in an error state (check its web interface)?"
                )
            self._socket.settimeout(remaining)
            try:
                data = self._socket.recv(4096)
            except (TimeoutError, socket.timeout):
                continue
            except OSError as error:
                self._drop_socket()
                raise WSG50ConnectionError(f"WSG50 at {self.config.address}: connection lost ({error}); reconnect") from error
            if not data:
                self._drop_socket()
                raise WSG50ConnectionError(
                    f"WSG50 at {self.config.address} closed the connection while 0x{waiting_for:02X} was outstanding: "
                    "reconnect; after an unannounced disconnect the gripper may need its fault acknowledged"
                )
            errors_before = self._reader.checksum_errors
            self._backlog.extend(self._reader.feed(data))
            if self._reader.checksum_errors > errors_before:
                raise WSG50ProtocolError(
                    f"WSG50 at {self.config.address}: reply with a bad checksum while waiting for 0x{waiting_for:02X} "
                    "(noise on the link, or the gripper's checksum option is disabled: enable it)"
                )
        return self._backlog.pop(0)

    def _await(self, command_id: int, deadline: float) -> proto.Packet:
        """The next reply carrying ``command_id``; late finals of other pending motions are resolved on the way."""
        while True:
            packet = self._read_packet(command_id, deadline)
            if len(packet.payload) < 2:
                raise WSG50ProtocolError(
                    f"WSG50 at {self.config.address}: reply 0x{packet.command_id:02X} has {len(packet.payload)} payload bytes, "
                    "no room for the 2-byte status code (malformed packet)"
                )
            if packet.command_id == command_id:
                return packet
            if packet.command_id in self._pending_motion and packet.status != proto.Status.E_CMD_PENDING:
                self._resolve_motion(packet)
                continue
            self.unexpected_replies += 1
            logger.debug("WSG50: ignoring unsolicited reply 0x%02X (%s)", packet.command_id, proto.status_name(packet.status))

    def _resolve_motion(self, packet: proto.Packet) -> None:
        self._pending_motion.discard(packet.command_id)
        self.last_motion_status[packet.command_id] = packet.status

    def _raise_status(self, command_id: int, status: int) -> None:
        name = proto.status_name(status)
        fix = _STATUS_FIXES.get(status, "see the WSG command set reference for this status code")
        fix = fix.format(host=self.config.host, port=self.config.port)
        if status == proto.Status.E_CMD_UNKNOWN and command_id in (self.config.script_speed_id, self.config.script_measure_id):
            fix = "the command-and-measure gripper script is not running: start it on the gripper (web interface > Scripting) or use velocity_mode='increment'"
        elif status == proto.Status.E_CMD_UNKNOWN:
            fix = "this firmware does not know the command"
        raise WSG50StatusError(f"WSG50 at {self.config.address}: command 0x{command_id:02X} answered {name}: {fix}", status, command_id)

    def _request(self, command_id: int, payload: bytes = b"", *, wait_final: bool = False, accept: tuple[int, ...] = ()) -> proto.Packet:
        """Send one command and return its reply (the final one for a motion when ``wait_final``)."""
        with self._lock:
            if command_id in self._pending_motion:
                self._wait_pending(command_id)
            self._send(command_id, payload)
            deadline = time.monotonic() + self.config.timeout_s
            reply = self._await(command_id, deadline)
            if reply.status == proto.Status.E_CMD_PENDING and command_id in proto.MOTION_COMMANDS:
                self._pending_motion.add(command_id)
                if not wait_final:
                    return reply
                reply = self._await_final(command_id)
            if reply.status != proto.Status.E_SUCCESS and reply.status not in accept:
                self._raise_status(command_id, reply.status)
            return reply

    def _await_final(self, command_id: int, timeout_s: float | None = None) -> proto.Packet:
        deadline = time.monotonic() + (timeout_s if timeout_s is not None else max(self.config.timeout_s, 10.0))
        while True:
            reply = self._await(command_id, deadline)
            if reply.status != proto.Status.E_CMD_PENDING:
                self._resolve_motion(reply)
                return reply

    def _wait_pending(self, command_id: int) -> None:
        """Collect the final reply of a motion still pending before reusing its id."""
        try:
            self._await_final(command_id, self.config.timeout_s)
        except WSG50TimeoutError:
            raise WSG50Error(
                f"WSG50 at {self.config.address}: motion 0x{command_id:02X} is still running; stop() it before sending another"
            ) from None

    # ---- commands ------------------------------------------------------------------------

    def homing(self, direction: int = 0, wait: bool = True) -> None:
        """Reference the fingers (0x20); required once after power-up."""
        self._request(proto.CommandId.HOMING, proto.homing_payload(direction), wait_final=wait)

    def move(self, width_mm: float, speed_mm_s: float, *, stop_on_block: bool = False, wait: bool = False) -> int:
        """Position the fingers (0x21) at ``width_mm`` with ``speed_mm_s``; returns the status (pending or final)."""
        width, speed = self._check_width_speed(width_mm, speed_mm_s)
        reply = self._request(
            proto.CommandId.MOVE,
            proto.move_payload(width, speed, stop_on_block=stop_on_block),
            wait_final=wait,
            accept=(proto.Status.E_CMD_ABORTED, proto.Status.E_AXIS_BLOCKED),
        )
        return reply.status

    def stop(self) -> None:
        """Stop any finger motion (0x22); the running motion's late reply is collected."""
        with self._lock:
            self._request(proto.CommandId.STOP)
            for command_id in sorted(self._pending_motion):
                try:
                    self._await_final(command_id, self.config.timeout_s)
                except WSG50TimeoutError:
                    logger.warning("WSG50: no final reply for 0x%02X after stop; forgetting it", command_id)
                    self._pending_motion.discard(command_id)
            self._moving_by_velocity = False

    def acknowledge_fault(self) -> None:
        """Acknowledge a FAST STOP or fault (0x24 with the ASCII bytes 'ack')."""
        self._request(proto.CommandId.ACK_FAULT, b"ack")

    def grasp(self, width_mm: float, speed_mm_s: float, wait: bool = True) -> int:
        """Grasp a part of nominal ``width_mm`` (0x25), closing at ``speed_mm_s`` with the set force limit."""
        width, speed = self._check_width_speed(width_mm, speed_mm_s)
        return self._request(proto.CommandId.GRASP, proto.width_speed_payload(width, speed), wait_final=wait).status

    def release(self, width_mm: float, speed_mm_s: float, wait: bool = True) -> int:
        """Release a grasped part (0x26), opening to ``width_mm`` at ``speed_mm_s``."""
        width, speed = self._check_width_speed(width_mm, speed_mm_s)
        return self._request(proto.CommandId.RELEASE, proto.width_speed_payload(width, speed), wait_final=wait).status

    def set_force_limit(self, force_n: float) -> None:
        """Set the grasping force limit in N (0x32)."""
        if not math.isfinite(force_n) or not 0 < force_n <= self.config.force_limit_n:
            raise ValueError(f"force limit must be in (0, {self.config.force_limit_n}] N (WSG50Config.force_limit_n), got {force_n}")
        self._request(proto.CommandId.SET_FORCE_LIMIT, proto.float_payload(force_n))

    def system_state(self) -> proto.SystemFlag:
        """The 32-bit system state flags (0x40)."""
        reply = self._request(proto.CommandId.GET_SYSTEM_STATE, proto.value_request_payload())
        return self._decode(proto.parse_system_state, reply.parameters)

    def width_mm(self) -> float:
        """Current opening width in mm (0x43)."""
        return self._read_float(proto.CommandId.GET_WIDTH, "opening width")

    def speed_mm_s(self) -> float:
        """Current finger speed in mm/s (0x44)."""
        return self._read_float(proto.CommandId.GET_SPEED, "finger speed")

    def force_n(self) -> float:
        """Current grasping force in N (0x45)."""
        return self._read_float(proto.CommandId.GET_FORCE, "grasping force")

    def script_measure(self, command_id: int | None = None, width_mm: float = 0.0, speed_mm_s: float = 0.0) -> proto.ScriptMeasurement:
        """One exchange with the command-and-measure script (default: measure only, 0xB0)."""
        command_id = self.config.script_measure_id if command_id is None else command_id
        reply = self._request(command_id, proto.script_payload(width_mm, speed_mm_s))
        return self._decode(proto.parse_script_reply, reply.parameters)

    def read(self, *, with_speed: bool = True) -> GripperReading:
        """Width, speed and force in one call (script: one exchange; standard set: two or three).

        ``with_speed=False`` skips the speed query (``speed_mm_s`` is nan), saving a round trip in
        the 30 Hz loop, which needs only width and force.
        """
        with self._lock:
            if self.config.velocity_mode == "script":
                m = self.script_measure()
                return GripperReading(time.monotonic(), m.width_mm, m.speed_mm_s, m.motor_force_n)
            width = self.width_mm()
            speed = self.speed_mm_s() if with_speed else math.nan
            force = self.force_n()
            return GripperReading(time.monotonic(), width, speed, force)

    def set_velocity(self, opening_speed_mm_s: float, width_mm: float | None = None) -> None:
        """Drive the fingers at ``opening_speed_mm_s`` (positive opens); see the module docstring for the mode.

        ``width_mm``: a width just read, to spare the increment mode its own width query.
        """
        if not math.isfinite(opening_speed_mm_s):
            raise ValueError(f"gripper velocity must be finite, got {opening_speed_mm_s}")
        c = self.config
        speed = max(-c.max_speed_mm_s, min(c.max_speed_mm_s, opening_speed_mm_s))
        with self._lock:
            if c.velocity_mode == "script":
                if abs(speed) < c.velocity_deadband_mm_s:
                    speed = 0.0
                self.script_measure(c.script_speed_id, 0.0, speed)
                return
            if abs(speed) < c.velocity_deadband_mm_s:
                if self._moving_by_velocity or self._pending_motion:
                    self.stop()
                return
            width = self.width_mm() if width_mm is None else width_mm
            target = min(c.max_width_mm, max(c.min_width_mm, width + speed * c.velocity_horizon_s))
            if self._pending_motion:
                self.stop()
            if abs(target - width) < 1e-3:
                return
            self.move(target, max(c.min_speed_mm_s, abs(speed)))
            self._moving_by_velocity = True

    # ---- helpers -------------------------------------------------------------------------

    def _check_width_speed(self, width_mm: float, speed_mm_s: float) -> tuple[float, float]:
        c = self.config
        if not math.isfinite(width_mm) or not c.min_width_mm <= width_mm <= c.max_width_mm:
            raise ValueError(f"width must be within the stroke [{c.min_width_mm}, {c.max_width_mm}] mm, got {width_mm}")
        if not math.isfinite(speed_mm_s) or speed_mm_s <= 0:
            raise ValueError(f"speed must be a positive number of mm/s, got {speed_mm_s}")
        return width_mm, min(c.max_speed_mm_s, max(c.min_speed_mm_s, speed_mm_s))

    def _read_float(self, command_id: int, what: str) -> float:
        reply = self._request(command_id, proto.value_request_payload())
        return self._decode(lambda p: proto.parse_float(p, what), reply.parameters)

    def _decode(self, parse, parameters: bytes):
        try:
            return parse(parameters)
        except proto.PacketError as error:
            raise WSG50ProtocolError(f"WSG50 at {self.config.address}: malformed reply: {error}") from error
