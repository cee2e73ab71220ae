"""A fake WSG50 on 127.0.0.1 that speaks the real binary protocol, for tests and hardware-free demos.

It simulates the finger width (constant-speed motion to a target, an optional object that blocks
closing and then reads the force limit as grasp force), the asynchronous motion replies
(``E_CMD_PENDING`` then a final status), ``E_ALREADY_RUNNING`` for a motion command while another
runs, ``STOP`` aborting the running motion, and optionally the command-and-measure script ids.
Faults can be injected into the next reply: a bad checksum, a malformed packet, a hang-up, silence.
"""

from __future__ import annotations

import logging
import socket
import struct
import threading
import time
from dataclasses import dataclass, field

from lerobot_umift.background import BackgroundLoop
from lerobot_umift.hardware import wsg50_protocol as proto

logger = logging.getLogger(__name__)
S = proto.Status
C = proto.CommandId

FAULTS = ("bad_checksum", "malformed", "disconnect", "silent", "garbage_prefix")


@dataclass
class FakeFingers:
    """Finger state of the fake: width moving at constant speed towards a target."""

    width_mm: float = 50.0
    target_mm: float = 50.0
    speed_mm_s: float = 0.0
    object_width_mm: float | None = None
    force_limit_n: float = 80.0
    min_width_mm: float = 0.0
    max_width_mm: float = 110.0
    referenced: bool = False
    motion_id: int | None = None
    stop_on_block: bool = False
    holding: bool = False
    last_update_s: float = field(default_factory=time.monotonic)

    def lower_stop_mm(self) -> float:
        """Where closing fingers stop: the object's width if one is between them, else the stroke end."""
        if self.object_width_mm is not None and self.width_mm >= self.object_width_mm - 1e-9:
            return self.object_width_mm
        return self.min_width_mm

    def advance(self, now_s: float) -> None:
        """Move towards the target for the time elapsed since the last update."""
        dt = max(0.0, now_s - self.last_update_s)
        self.last_update_s = now_s
        if self.motion_id is None:
            return
        step = self.speed_mm_s * dt
        lower = self.lower_stop_mm()
        target = max(lower, min(self.max_width_mm, self.target_mm))
        if self.width_mm < target:
            self.width_mm = min(target, self.width_mm + step)
        else:
            self.width_mm = max(target, self.width_mm - step)

    @property
    def blocked(self) -> bool:
        """Closing against the object (or the stroke end) short of the target."""
        return self.motion_id is not None and self.target_mm < self.lower_stop_mm() - 1e-9 and self.width_mm <= self.lower_stop_mm() + 1e-9

    @property
    def arrived(self) -> bool:
        """At the commanded target."""
        return abs(self.width_mm - self.target_mm) < 1e-6

    @property
    def grasp_force_n(self) -> float:
        """Force on the object: the force limit while pressed against it, else 0."""
        pressing = self.object_width_mm is not None and self.width_mm <= self.object_width_mm + 1e-9
        return self.force_limit_n if pressing and (self.holding or self.blocked) else 0.0


class FakeWSG50Server:
    """One-client TCP server on 127.0.0.1 (port 0 picks a free one); use as a context manager."""

    def __init__(self, port: int = 0, *, script_loaded: bool = False, fingers: FakeFingers | None = None, tick_s: float = 0.002) -> None:
        self.fingers = fingers or FakeFingers()
        self.script_loaded = script_loaded
        self.tick_s = tick_s
        self.received: list[proto.Packet] = []
        self.announced_disconnect = False
        self.connections = 0
        self._faults: list[str] = []
        self._lock = threading.Lock()
        self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listener.bind(("127.0.0.1", port))
        self._listener.listen(1)
        self._listener.settimeout(0.05)
        self.port = self._listener.getsockname()[1]
        self._client: socket.socket | None = None
        self._serving = BackgroundLoop(self._serve, name="fake-wsg50")

    @property
    def host(self) -> str:
        """Always 127.0.0.1."""
        return "127.0.0.1"

    def start(self) -> FakeWSG50Server:
        """Start serving in a background thread."""
        self._serving.start()
        return self

    def close(self) -> None:
        """Stop serving and close every socket."""
        self._serving.stop()
        self._listener.close()

    def __enter__(self) -> FakeWSG50Server:
        return self.start()

    def __exit__(self, *exc_info) -> None:
        self.close()

    def inject(self, fault: str) -> None:
        """Corrupt the next reply: one of ``FAULTS``."""
        if fault not in FAULTS:
            raise ValueError(f"unknown fault {fault!r}; choose one of {FAULTS}")
        with self._lock:
            self._faults.append(fault)

    def commands(self, command_id: int) -> list[proto.Packet]:
        """The received packets with ``command_id``, in order."""
        with self._lock:
            return [p for p in self.received if p.command_id == command_id]

    # ---- serving ---------------------------------------------------------------------------

    def _serve(self) -> None:
        while not self._serving.stop_requested.is_set():
            try:
                client, _ = self._listener.accept()
            except (TimeoutError, socket.timeout):
                continue
            except OSError:
                return
            self.connections += 1
            client.settimeout(self.tick_s)
            client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._client = client
            try:
                self._session(client)
            finally:
                client.close()
                self._client = None

    def _session(self, client: socket.socket) -> None:
        reader = proto.PacketReader()
        while not self._serving.stop_requested.is_set():
            try:
                data = client.recv(4096)
                if not data:
                    return
            except (TimeoutError, socket.timeout):
                data = b""
            except OSError:
                return
            with self._lock:
                self.fingers.advance(time.monotonic())
                outgoing = self._finish_motion()
                for packet in reader.feed(data):
                    self.received.append(packet)
                    outgoing.extend(self._handle(packet))
            if outgoing and not self._send(client, outgoing):
                return

    def _send(self, client: socket.socket, replies: list[proto.Packet]) -> bool:
        """Send the replies in one write (the last one carries any injected fault)."""
        with self._lock:
            fault = self._faults.pop(0) if self._faults else None
        reply = replies[-1]
        head = b"".join(proto.encode_packet(p) for p in replies[:-1])
        frame = proto.encode_packet(reply)
        if fault == "disconnect":
            client.shutdown(socket.SHUT_RDWR)
            return False
        if fault == "silent":
            return True
        if fault == "bad_checksum":
            frame = frame[:-2] + bytes([frame[-2] ^ 0xFF, frame[-1]])
        elif fault == "malformed":
            frame = proto.encode_packet(proto.Packet(reply.command_id, b"\x00"))
        elif fault == "garbage_prefix":
            frame = b"\x13\x37\xaa\x00" + frame
        try:
            client.sendall(head + frame)
        except OSError:
            return False
        return True

    def _finish_motion(self) -> list[proto.Packet]:
        f = self.fingers
        if f.motion_id is None:
            return []
        if f.motion_id == -1:  # driven by the script: it just stops at its target, no replies
            if f.arrived:
                f.motion_id, f.speed_mm_s = None, 0.0
            return []
        if f.arrived or (f.blocked and (f.stop_on_block or f.motion_id == C.GRASP)):
            motion = f.motion_id
            if motion == C.GRASP:
                status = S.E_SUCCESS if f.blocked else S.E_CMD_FAILED
                f.holding = f.blocked
            elif f.blocked:
                status = S.E_AXIS_BLOCKED
            else:
                status = S.E_SUCCESS
            if motion == C.HOMING:
                f.referenced = True
            f.motion_id = None
            f.speed_mm_s = 0.0
            f.target_mm = f.width_mm
            return [proto.Packet(motion, proto.reply_payload(status))]
        return []

    def _start_motion(self, command_id: int, target_mm: float, speed_mm_s: float, stop_on_block: bool = False) -> list[proto.Packet]:
        f = self.fingers
        if f.motion_id is not None:
            return [proto.Packet(command_id, proto.reply_payload(S.E_ALREADY_RUNNING))]
        if command_id != C.HOMING and not f.referenced:
            return [proto.Packet(command_id, proto.reply_payload(S.E_NOT_INITIALIZED))]
        if not f.min_width_mm <= target_mm <= f.max_width_mm or speed_mm_s <= 0:
            return [proto.Packet(command_id, proto.reply_payload(S.E_RANGE_ERROR))]
        f.motion_id, f.target_mm, f.speed_mm_s, f.stop_on_block = command_id, target_mm, speed_mm_s, stop_on_block
        f.holding = False
        return [proto.Packet(command_id, proto.reply_payload(S.E_CMD_PENDING))]

    def _handle(self, packet: proto.Packet) -> list[proto.Packet]:
        f = self.fingers
        cid, payload = packet.command_id, packet.payload

        def reply(status: int, parameters: bytes = b"") -> list[proto.Packet]:
            return [proto.Packet(cid, proto.reply_payload(status, parameters))]

        try:
            if cid == C.DISCONNECT:
                self.announced_disconnect = True
                return reply(S.E_SUCCESS)
            if cid == C.HOMING:
                if len(payload) != 1:
                    return reply(S.E_CMD_FORMAT_ERROR)
                return self._start_motion(cid, f.max_width_mm, 420.0)  # homing at full speed keeps tests short
            if cid == C.MOVE:
                flags, width, speed = proto.parse_move_payload(payload)
                return self._start_motion(cid, width, speed, stop_on_block=bool(flags & proto.MOVE_FLAG_STOP_ON_BLOCK))
            if cid in (C.GRASP, C.RELEASE):
                width, speed = proto.parse_width_speed_payload(payload)
                target = f.min_width_mm if cid == C.GRASP else width
                if cid == C.GRASP and not f.min_width_mm <= width <= f.max_width_mm:
                    return reply(S.E_RANGE_ERROR)
                return self._start_motion(cid, target, speed)
            if cid == C.STOP:
                if payload:
                    return reply(S.E_NO_PARAM_EXPECTED)
                out = []
                if f.motion_id is not None:
                    out.append(proto.Packet(f.motion_id, proto.reply_payload(S.E_CMD_ABORTED)))
                    f.motion_id, f.speed_mm_s, f.target_mm = None, 0.0, f.width_mm
                return out + reply(S.E_SUCCESS)
            if cid == C.ACK_FAULT:
                return reply(S.E_SUCCESS if payload == b"ack" else S.E_CMD_FORMAT_ERROR)
            if cid == C.SET_FORCE_LIMIT:
                if len(payload) != 4:
                    return reply(S.E_CMD_FORMAT_ERROR)
                (force,) = struct.unpack("<f", payload)
                if not 0 < force <= 80.0:
                    return reply(S.E_RANGE_ERROR)
                f.force_limit_n = force
                return reply(S.E_SUCCESS)
            if cid in (C.GET_SYSTEM_STATE, C.GET_WIDTH, C.GET_SPEED, C.GET_FORCE):
                if len(payload) != 3:
                    return reply(S.E_CMD_FORMAT_ERROR)
                if cid == C.GET_SYSTEM_STATE:
                    return reply(S.E_SUCCESS, struct.pack("<I", int(self._flags())))
                value = {C.GET_WIDTH: f.width_mm, C.GET_SPEED: self._signed_speed(), C.GET_FORCE: f.grasp_force_n}[cid]
                return reply(S.E_SUCCESS, proto.float_payload(value))
            if cid in (proto.SCRIPT_MEASURE_ID, proto.SCRIPT_POSITION_ID, proto.SCRIPT_SPEED_ID) and self.script_loaded:
                return self._script(cid, payload)
        except proto.PacketError:
            return reply(S.E_CMD_FORMAT_ERROR)
        return reply(S.E_CMD_UNKNOWN)

    def _script(self, cid: int, payload: bytes) -> list[proto.Packet]:
        f = self.fingers
        if len(payload) != 9:
            return [proto.Packet(cid, proto.reply_payload(S.E_CMD_FORMAT_ERROR))]
        _, width, speed = struct.unpack("<Bff", payload)
        # The script drives the axis itself: no pending/final replies, one measurement per command.
        if cid == proto.SCRIPT_POSITION_ID:
            f.motion_id, f.target_mm, f.speed_mm_s = -1, width, abs(speed)
        elif cid == proto.SCRIPT_SPEED_ID:
            if speed == 0.0:
                f.motion_id, f.speed_mm_s, f.target_mm = None, 0.0, f.width_mm
            else:
                f.motion_id, f.speed_mm_s = -1, abs(speed)
                f.target_mm = f.max_width_mm if speed > 0 else f.min_width_mm
        measurement = proto.ScriptMeasurement(int(self._flags()) & 0xFF, f.width_mm, self._signed_speed(), f.grasp_force_n, 0.0, 0.0)
        return [proto.Packet(cid, proto.reply_payload(S.E_SUCCESS, proto.script_reply_parameters(measurement)))]

    def _signed_speed(self) -> float:
        f = self.fingers
        if f.motion_id is None or f.arrived or f.blocked:
            return 0.0
        return f.speed_mm_s if f.target_mm > f.width_mm else -f.speed_mm_s

    def _flags(self) -> proto.SystemFlag:
        f = self.fingers
        flags = proto.SystemFlag(0)
        if f.referenced:
            flags |= proto.SystemFlag.REFERENCED
        if f.motion_id is not None and not f.arrived and not f.blocked:
            flags |= proto.SystemFlag.MOVING
        if f.blocked:
            flags |= proto.SystemFlag.BLOCKED_MINUS
        if f.motion_id is None:
            flags |= proto.SystemFlag.AXIS_STOPPED
        if self.script_loaded:
            flags |= proto.SystemFlag.SCRIPT_RUNNING
        return flags
