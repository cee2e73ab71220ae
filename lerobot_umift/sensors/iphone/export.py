"""Offline reader for a phone recording exported by the app (SPEC 3), in the forms such exports take.

A phone export folder holds (file names are matched loosely; the first match wins):

- poses: any ``*.json`` with ``poseTimes`` (s, phone clock) and ``poseTransforms`` (per pose 16 numbers,
  row-major, or a 4x4 nested list; a column-major dump, as ``simd_float4x4`` serialises, is detected
  by its translation sitting in the last row and transposed);
- RGB: a video (``rgb.mp4``, ``*.mov``, ``*.mp4``) or a folder ``rgb/`` of JPEG/PNG frames (sorted by name);
- depth: ``depth.npz`` (``times``, ``depth_m``), or a folder ``depth/`` of ``.npy`` float32 metres,
  16-bit PNG millimetres, or raw ``.bin`` float32 (``depth_size_hw``, 240x320 by default);
- timestamps of RGB / depth: ``rgb_times.json`` / ``depth_times.json`` (``{"times": [...]}``), or keys
  ``rgbTimes`` / ``depthTimes`` in the pose JSON; without them, a stream with exactly one frame per
  pose takes the pose times (the app stamps one pose per camera frame). Anything else is an error
  naming the file to add.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")

logger = logging.getLogger(__name__)


class PhoneExportError(ValueError):
    """An export folder that cannot be read; the message names the missing file."""


@dataclass
class PhoneExport:
    """The phone's streams, on the phone clock."""

    rgb_times_s: np.ndarray
    rgb: np.ndarray  # (N, H, W, 3) uint8
    depth_times_s: np.ndarray
    depth_m: np.ndarray  # (M, H, W) float32
    pose_times_s: np.ndarray
    world_T_camera: np.ndarray  # (K, 4, 4)


def _as_transforms(values) -> np.ndarray:
    try:
        matrices = np.asarray(values, dtype=float).reshape(-1, 4, 4)
    except (TypeError, ValueError):
        raise PhoneExportError("poseTransforms must hold 16 numbers per pose") from None
    # Column-major dumps put the translation in the last row and 0 0 0 1 in the last column; decide
    # for the whole export (a pose at the origin alone cannot tell).
    translation_in_row = np.any(np.abs(matrices[:, 3, :3]) > 1e-9, axis=1)
    translation_in_column = np.any(np.abs(matrices[:, :3, 3]) > 1e-9, axis=1)
    if np.any(translation_in_row) and not np.any(translation_in_column):
        matrices = np.transpose(matrices, (0, 2, 1))
    if not np.allclose(matrices[:, 3], [0, 0, 0, 1], atol=1e-4):
        raise PhoneExportError("poseTransforms are not rigid transforms (expected 16 numbers per pose, row- or column-major)")
    return matrices


def _find_pose_json(folder: Path) -> tuple[Path, dict]:
    for path in sorted(folder.glob("*.json")):
        try:
            data = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if isinstance(data, dict) and "poseTimes" in data and "poseTransforms" in data:
            return path, data
    raise PhoneExportError(f"{folder} has no pose JSON (a *.json with poseTimes and poseTransforms): export the ARKit poses from the app")


def _times(folder: Path, name: str, pose_data: dict, key: str, count: int, pose_times: np.ndarray) -> np.ndarray:
    path = folder / f"{name}_times.json"
    if path.exists():
        times = np.asarray(json.loads(path.read_text())["times"], dtype=float)
    elif key in pose_data:
        times = np.asarray(pose_data[key], dtype=float)
    elif count == len(pose_times):
        # SPEC 3 aligns streams by timestamp, never by index: this export states no times for the frames,
        # so they are taken as the poses' only because the counts agree. Say so.
        logger.warning(
            "%s: no %s times (%s_times.json or %s in the pose JSON): taking the pose times, as the counts agree (%d)",
            folder, name, name, key, count,
        )
        times = pose_times.copy()
    else:
        raise PhoneExportError(
            f"{folder}: {count} {name} frames but {len(pose_times)} poses and no {name}_times.json: "
            f"add {name}_times.json with the phone timestamp of every {name} frame"
        )
    if len(times) != count:
        raise PhoneExportError(f"{folder}: {count} {name} frames but {len(times)} {name} timestamps")
    return times


def read_video(path: Path) -> np.ndarray:
    """All frames of a video file as (N, H, W, 3) RGB uint8."""
    import cv2

    if not Path(path).is_file():
        raise PhoneExportError(f"{path} is not a video file")
    capture = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB))
    capture.release()
    if not frames:
        raise PhoneExportError(f"{path} could not be decoded (no frames): re-export the RGB video as H.264/HEVC mp4")
    return np.asarray(frames, dtype=np.uint8)


def _read_rgb(folder: Path) -> np.ndarray:
    import cv2

    for pattern in ("rgb.mp4", "rgb.mov", "*.mp4", "*.mov", "*.MOV"):
        videos = sorted(folder.glob(pattern))
        if videos:
            return read_video(videos[0])
    frames_dir = folder / "rgb"
    if frames_dir.is_dir():
        paths = sorted(p for p in frames_dir.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if paths:
            return np.asarray([cv2.cvtColor(cv2.imread(str(p), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB) for p in paths], dtype=np.uint8)
    raise PhoneExportError(f"{folder} has no RGB video (rgb.mp4, *.mov) nor rgb/ frames: export the main camera stream")


def _read_depth_frames(folder: Path, size_hw: tuple[int, int]) -> np.ndarray | None:
    import cv2

    frames_dir = folder / "depth"
    if not frames_dir.is_dir():
        return None
    frames = []
    for path in sorted(frames_dir.iterdir()):
        suffix = path.suffix.lower()
        if suffix == ".npy":
            frames.append(np.load(path, allow_pickle=False).astype(np.float32))
        elif suffix == ".png":
            frames.append(cv2.imread(str(path), cv2.IMREAD_UNCHANGED).astype(np.float32) / 1000.0)  # 16-bit mm
        elif suffix == ".bin":
            raw = np.fromfile(path, dtype="<f4")
            if raw.size != size_hw[0] * size_hw[1]:
                raise PhoneExportError(f"{path} holds {raw.size} float32 values, expected {size_hw[0]}x{size_hw[1]}: pass depth_size_hw")
            frames.append(raw.reshape(size_hw))
    return np.asarray(frames, dtype=np.float32) if frames else None


def read_phone_export(folder: str | Path, depth_size_hw: tuple[int, int] = (240, 320)) -> PhoneExport:
    """Read an export folder (see the module docstring); times stay on the phone clock."""
    folder = Path(folder)
    if not folder.is_dir():
        raise PhoneExportError(f"{folder} is not a folder: pass the phone export folder")
    _, pose_data = _find_pose_json(folder)
    pose_times = np.asarray(pose_data["poseTimes"], dtype=float)
    world_T_camera = _as_transforms(pose_data["poseTransforms"])
    if len(pose_times) != len(world_T_camera):
        raise PhoneExportError(f"{folder}: {len(pose_times)} poseTimes but {len(world_T_camera)} poseTransforms")
    rgb = _read_rgb(folder)
    rgb_times = _times(folder, "rgb", pose_data, "rgbTimes", len(rgb), pose_times)
    if (folder / "depth.npz").exists():
        with np.load(folder / "depth.npz", allow_pickle=False) as archive:
            depth, depth_times = archive["depth_m"].astype(np.float32), archive["times"].astype(float)
        if len(depth_times) != len(depth):
            raise PhoneExportError(
                f"{folder}/depth.npz holds {len(depth)} depth frames but {len(depth_times)} times: export it again "
                "with one time per frame"
            )
    else:
        depth = _read_depth_frames(folder, depth_size_hw)
        if depth is None:
            raise PhoneExportError(f"{folder} has no depth (depth.npz or a depth/ folder of .npy/.png/.bin frames): export the LiDAR depth")
        depth_times = _times(folder, "depth", pose_data, "depthTimes", len(depth), pose_times)
    order = np.argsort(pose_times, kind="stable")
    return PhoneExport(rgb_times, rgb, depth_times, depth, pose_times[order], world_T_camera[order])
