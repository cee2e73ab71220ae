"""Decoding of the phone's socket.io payloads into arrays: strict, bounded, and never executing anything.

Payloads (SPEC 3; the public app sends the two image events, ``pose`` is ours):

- ``rgb``: a base64 string, or ``{"image": <base64>, "timestamp": <phone s>}`` (a socket.io binary
  attachment in place of the base64 text is accepted too, for every image-like payload). The bytes are a JPEG
  or PNG (the public app) or raw ``H*W*3`` RGB bytes of the configured size (240x320).
- ``depth``: a base64 string, or ``{"depth": <base64>, "timestamp": <phone s>}``: raw little-endian
  float32 metres, ``H*W`` values (the public app sends 240x320).
- ``pose``: ``{"timestamp": <phone s>, "transform": [16 floats]}``: ARKit world_T_camera, row-major
  (a nested 4x4 list is accepted too).
- ``width``: ``{"timestamp": <phone s>, "width_m": <float>}``: a gripper width measured elsewhere (for a
  client that runs its own ArUco detection or reads a width encoder).

A message without ``timestamp`` is stamped on arrival. Anything else raises :class:`MessageError`
(the receiver counts and drops it). Input only ever reaches ``base64`` decoding, ``numpy`` buffer
views and OpenCV's JPEG/PNG decoders, after the encoded image's declared size has been checked.
"""

from __future__ import annotations

import base64
import binascii
import math
import struct
from dataclasses import dataclass

import numpy as np


class MessageError(ValueError):
    """A payload that is malformed (``reason="malformed"``) or too large (``reason="oversized"``)."""

    def __init__(self, message: str, reason: str = "malformed") -> None:
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class MessageLimits:
    """What the receiver accepts.

    Args:
        rgb_height / rgb_width: size of raw RGB frames and the largest encoded image accepted
            (SPEC 3: the public live stream is 320x240).
        depth_height / depth_width: size of the float32 depth map (SPEC 3: 240x320).
        max_message_bytes: larger payloads are dropped before decoding.
        max_image_pixels: encoded images declaring more pixels are dropped before decoding (a
            decompression bomb never reaches the decoder).
    """

    rgb_height: int = 240
    rgb_width: int = 320
    depth_height: int = 240
    depth_width: int = 320
    max_message_bytes: int = 2_000_000
    max_image_pixels: int = 1920 * 1440

    def __post_init__(self) -> None:
        for name in ("rgb_height", "rgb_width", "depth_height", "depth_width", "max_message_bytes", "max_image_pixels"):
            if getattr(self, name) <= 0:
                raise ValueError(f"MessageLimits.{name} must be positive, got {getattr(self, name)}")


def _field(payload, key: str):
    """(base64 text or binary attachment, timestamp) of an image-like payload."""
    if isinstance(payload, (str, bytes, bytearray)):
        return payload, None
    if isinstance(payload, dict):
        data = payload.get(key, payload.get("data"))
        if not isinstance(data, (str, bytes, bytearray)):
            raise MessageError(f"payload has no base64 string or binary data under {key!r} (keys: {sorted(map(str, payload))[:6]})")
        return data, _timestamp(payload)
    raise MessageError(f"payload must be a base64 string, binary data or an object, got {type(payload).__name__}")


def _timestamp(payload: dict) -> float | None:
    value = payload.get("timestamp")
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise MessageError(f"timestamp must be a finite number of seconds, got {value!r}")
    return float(value)


def _b64(text: str | bytes | bytearray, limits: MessageLimits) -> bytes:
    """Payload bytes: a socket.io binary attachment as is, a string base64-decoded."""
    if len(text) > limits.max_message_bytes:
        raise MessageError(f"payload of {len(text)} bytes exceeds max_message_bytes={limits.max_message_bytes}", "oversized")
    if isinstance(text, (bytes, bytearray)):
        return bytes(text)
    if text.startswith("data:"):  # a data URL from a web client
        text = text.partition(",")[2]
    try:
        return base64.b64decode(text, validate=True)
    except (binascii.Error, ValueError) as error:
        raise MessageError(f"payload is not valid base64: {error}") from None


def encoded_image_size(data: bytes) -> tuple[int, int] | None:
    """(height, width) declared by a PNG or JPEG header, or None if ``data`` is neither."""
    if data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) >= 24:
        width, height = struct.unpack(">II", data[16:24])
        return height, width
    if data[:2] == b"\xff\xd8":
        index = 2
        while index + 9 <= len(data):
            if data[index] != 0xFF:
                return (0, 0)  # corrupt marker stream
            marker = data[index + 1]
            if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
                index += 2
                continue
            length = struct.unpack(">H", data[index + 2 : index + 4])[0]
            if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
                height, width = struct.unpack(">HH", data[index + 5 : index + 9])
                return height, width
            index += 2 + length
        return (0, 0)
    return None


def decode_rgb(payload, limits: MessageLimits) -> tuple[np.ndarray, float | None]:
    """An ``rgb`` payload -> ((H, W, 3) uint8 RGB, phone timestamp or None)."""
    import cv2

    text, stamp = _field(payload, "image")
    data = _b64(text, limits)
    expected_raw = limits.rgb_height * limits.rgb_width * 3
    size = encoded_image_size(data)
    if len(data) == expected_raw:
        # Raw pixels, unless they are a JPEG or PNG that happens to be as long (raw pixels can start with a
        # JPEG's two magic bytes too: only a successful decode decides)
        if size is not None and 0 < size[0] * size[1] <= limits.max_image_pixels:
            bgr = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
            if bgr is not None and bgr.shape[:2] == size:
                return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), stamp
        return np.frombuffer(data, dtype=np.uint8).reshape(limits.rgb_height, limits.rgb_width, 3).copy(), stamp
    if size is None:
        raise MessageError(f"rgb payload is neither JPEG, PNG nor {expected_raw} raw RGB bytes ({len(data)} bytes)")
    height, width = size
    if height * width > limits.max_image_pixels:
        raise MessageError(f"rgb image declares {width}x{height} pixels (limit {limits.max_image_pixels})", "oversized")
    if height * width == 0:
        raise MessageError("rgb image header is corrupt (no size found)")
    bgr = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if bgr is None or bgr.shape[:2] != (height, width):
        raise MessageError("rgb image could not be decoded (truncated or corrupt JPEG/PNG)")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), stamp


def decode_depth(payload, limits: MessageLimits) -> tuple[np.ndarray, float | None]:
    """A ``depth`` payload -> ((H, W) float32 metres, phone timestamp or None). Non-finite pixels become 0 (no return)."""
    text, stamp = _field(payload, "depth")
    data = _b64(text, limits)
    expected = limits.depth_height * limits.depth_width * 4
    if len(data) != expected:
        raise MessageError(
            f"depth payload has {len(data)} bytes, expected {expected} ({limits.depth_height}x{limits.depth_width} float32)"
        )
    depth = np.frombuffer(data, dtype="<f4").reshape(limits.depth_height, limits.depth_width).astype(np.float32)
    depth[~np.isfinite(depth)] = 0.0
    if np.any(depth < 0):
        raise MessageError("depth payload holds negative distances")
    return depth, stamp


def decode_pose(payload, limits: MessageLimits) -> tuple[np.ndarray, float | None]:
    """A ``pose`` payload -> ((4, 4) world_T_camera, phone timestamp or None); rejects non-rigid matrices."""
    if not isinstance(payload, dict):
        raise MessageError(f"pose payload must be an object with 'transform' and 'timestamp', got {type(payload).__name__}")
    values = payload.get("transform")
    if not isinstance(values, list) or len(values) > 16:
        raise MessageError("pose payload needs 'transform': 16 numbers (row-major 4x4) or a 4x4 nested list")
    try:
        matrix = np.array(values, dtype=float).reshape(4, 4)
    except (TypeError, ValueError):
        raise MessageError("pose 'transform' must hold 16 numbers (row-major 4x4)") from None
    if not np.all(np.isfinite(matrix)):
        raise MessageError("pose 'transform' holds NaN or infinity")
    rotation = matrix[:3, :3]
    orthonormal = np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-3)
    if not (np.allclose(matrix[3], [0, 0, 0, 1], atol=1e-4) and orthonormal and np.linalg.det(rotation) > 0):
        raise MessageError(
            "pose 'transform' is not a rigid transform (row-major; last row 0 0 0 1, a rotation: orthonormal with "
            "determinant +1, not a reflection)"
        )
    return matrix, _timestamp(payload)


MAX_WIDTH_M = 0.5  # no handheld gripper opens wider; larger values are corrupt


def decode_width(payload, limits: MessageLimits) -> tuple[np.float32, float | None]:
    """A ``width`` payload -> (width in m, phone timestamp or None)."""
    if not isinstance(payload, dict):
        raise MessageError(f"width payload must be an object with 'width_m' and 'timestamp', got {type(payload).__name__}")
    value = payload.get("width_m")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= MAX_WIDTH_M:
        raise MessageError(f"width_m must be a number of metres in [0, {MAX_WIDTH_M}], got {value!r}")
    return np.float32(value), _timestamp(payload)
