"""A raw UMI-FT session on disk: what the device records before it becomes a dataset.

Layout (one folder per session; all times in seconds)::

    session.json            {"format": "umift-session", "version": 1, "phone_clock_offset_s": 0.0}
    coinft_left.csv         public per-finger CoinFT CSV (timestamp, Fx..Mz, C1..C12), laptop clock
    coinft_right.csv
    phone/poses.json        {"poseTimes": [...], "poseTransforms": [[16 values, row-major 4x4], ...]}
                            world_T_camera from ARKit, phone clock
    phone/rgb.mp4           main RGB video; phone/rgb_times.json {"times": [...]} (phone clock)
    phone/depth.npz         "times" (N,) and "depth_m" (N, H, W) float32 metres (phone clock)
    gripper_width.csv       optional "timestamp,width_m" (laptop clock); else ArUco on the RGB

``laptop time = phone time + phone_clock_offset_s``. :func:`read_session` returns every stream
on the laptop clock.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lerobot_umift.sensors.coinft.errors import CoinFTError
from lerobot_umift.sensors.coinft.recording import FingerCsvWriter, finger_csv_path, read_finger_csv

SESSION_FORMAT = "umift-session"
SESSION_VERSION = 1


class SessionError(ValueError):
    """A session folder that cannot be read; the message names the missing or broken file."""


@dataclass
class RawSession:
    """All streams of one session, on the laptop clock (after the phone clock offset)."""

    rgb_times_s: np.ndarray
    rgb: np.ndarray  # (N, H, W, 3) uint8
    depth_times_s: np.ndarray
    depth_m: np.ndarray  # (M, H, W) float32
    pose_times_s: np.ndarray
    world_T_camera: np.ndarray  # (K, 4, 4)
    wrench_times_s: np.ndarray
    wrench_left: np.ndarray  # (P, 6) sensor frame
    wrench_right: np.ndarray
    width_times_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    width_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    counts_left: np.ndarray | None = None
    counts_right: np.ndarray | None = None
    phone_clock_offset_s: float = 0.0

    def __post_init__(self) -> None:
        streams = (
            ("rgb", self.rgb_times_s, self.rgb),
            ("depth", self.depth_times_s, self.depth_m),
            ("pose", self.pose_times_s, self.world_T_camera),
            ("left wrench", self.wrench_times_s, self.wrench_left),
            ("right wrench", self.wrench_times_s, self.wrench_right),
            ("width", self.width_times_s, self.width_m),
        )
        for name, times, values in streams:
            times = np.asarray(times)
            if len(times) != len(values):
                raise SessionError(
                    f"the {name} stream has {len(values)} samples but {len(times)} time stamps: the session is "
                    "truncated or its files are from different recordings; export it again"
                )
            backwards = np.flatnonzero(np.diff(times) < 0)
            if len(backwards):
                first = int(backwards[0])
                raise SessionError(
                    f"the {name} time stamps go back in time after sample {first} ({times[first]:.6f} -> "
                    f"{times[first + 1]:.6f} s): streams are aligned by time, so they must be in recording order"
                )

    @property
    def start_s(self) -> float:
        """Earliest time any stream has data."""
        return float(min(t[0] for t in self._time_arrays() if len(t)))

    @property
    def end_s(self) -> float:
        """Latest time every stream still has data."""
        return float(min(t[-1] for t in self._time_arrays() if len(t)))

    def _time_arrays(self):
        arrays = [self.rgb_times_s, self.depth_times_s, self.pose_times_s, self.wrench_times_s]
        return arrays + ([self.width_times_s] if len(self.width_times_s) else [])


def write_session(path: str | Path, session: RawSession, rgb_fps: float = 60.0) -> Path:
    """Write ``session`` in the layout above (phone times converted back to the phone clock)."""
    import cv2

    root = Path(path)
    (root / "phone").mkdir(parents=True, exist_ok=True)
    offset = session.phone_clock_offset_s
    (root / "session.json").write_text(
        json.dumps({"format": SESSION_FORMAT, "version": SESSION_VERSION, "phone_clock_offset_s": offset}, indent=2)
    )
    zeros = np.zeros((len(session.wrench_times_s), 12))
    for finger, wrench, counts in (
        ("left", session.wrench_left, session.counts_left),
        ("right", session.wrench_right, session.counts_right),
    ):
        writer = FingerCsvWriter(finger_csv_path(root, finger))
        writer.write(session.wrench_times_s, wrench, zeros if counts is None else counts)
        writer.close()
    (root / "phone" / "poses.json").write_text(
        json.dumps(
            {
                "poseTimes": (session.pose_times_s - offset).tolist(),
                "poseTransforms": session.world_T_camera.reshape(-1, 16).tolist(),
            }
        )
    )
    height, width = session.rgb.shape[1:3]
    video = cv2.VideoWriter(str(root / "phone" / "rgb.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), rgb_fps, (width, height))
    for frame in session.rgb:
        video.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    video.release()
    (root / "phone" / "rgb_times.json").write_text(json.dumps({"times": (session.rgb_times_s - offset).tolist()}))
    np.savez_compressed(root / "phone" / "depth.npz", times=session.depth_times_s - offset, depth_m=session.depth_m.astype(np.float32))
    if len(session.width_times_s):
        with (root / "gripper_width.csv").open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(["timestamp", "width_m"])
            writer.writerows(zip(session.width_times_s.tolist(), session.width_m.tolist()))
    return root


def _require(path: Path, what: str) -> Path:
    if not path.exists():
        raise SessionError(f"session is missing {path.name} ({what}); expected at {path}")
    return path


def read_laptop_streams(root: str | Path) -> dict:
    """The laptop-side files of a session (both CoinFT CSVs, the optional width CSV) as RawSession fields."""
    root = Path(root)
    try:
        left = read_finger_csv(_require(finger_csv_path(root, "left"), "left CoinFT samples"))
        right = read_finger_csv(_require(finger_csv_path(root, "right"), "right CoinFT samples"))
    except CoinFTError as error:
        raise SessionError(str(error)) from None
    # One Teensy frame per row in both files: the same stamps, to the CSV's microsecond (epoch times
    # are ~1.8e9 s, so a relative tolerance would let hours of difference through).
    if len(left["timestamp"]) != len(right["timestamp"]) or not np.allclose(left["timestamp"], right["timestamp"], rtol=0.0, atol=1e-6):
        raise SessionError("coinft_left.csv and coinft_right.csv must hold the same timestamps (one Teensy frame per row)")
    for finger, table in (("left", left), ("right", right)):
        bad = ~np.all(np.isfinite(table["wrench"]), axis=1)
        if bad.any():
            raise SessionError(
                f"{finger_csv_path(root, finger).name} has {int(bad.sum())} of {len(bad)} rows without a wrench (recorded "
                "without a CoinFT calibration): a dataset of them would hold NaN forces. Record again with `umift coinft "
                "record --left-calibration <left.onnx> --right-calibration <right.onnx> ...`"
            )
    width_times, width = np.zeros(0), np.zeros(0)
    if (root / "gripper_width.csv").exists():
        table = np.loadtxt(root / "gripper_width.csv", delimiter=",", skiprows=1, ndmin=2)
        width_times, width = table[:, 0], table[:, 1]
    return {
        "wrench_times_s": left["timestamp"],
        "wrench_left": left["wrench"],
        "wrench_right": right["wrench"],
        "width_times_s": width_times,
        "width_m": width,
        "counts_left": left["counts"],
        "counts_right": right["counts"],
    }


def read_session(path: str | Path) -> RawSession:
    """Read a session folder; every stream is returned on the laptop clock."""
    import cv2

    root = Path(path)
    if not root.is_dir():
        raise SessionError(f"{root} is not a session folder (expected session.json, coinft_*.csv and phone/)")
    meta = json.loads(_require(root / "session.json", "session metadata").read_text())
    if meta.get("format") != SESSION_FORMAT:
        raise SessionError(f"{root / 'session.json'} is not a {SESSION_FORMAT} file (format={meta.get('format')!r})")
    offset = float(meta.get("phone_clock_offset_s", 0.0))
    laptop = read_laptop_streams(root)
    poses = json.loads(_require(root / "phone" / "poses.json", "ARKit poses").read_text())
    pose_times = np.asarray(poses["poseTimes"], dtype=float) + offset
    world_T_camera = np.asarray(poses["poseTransforms"], dtype=float).reshape(-1, 4, 4)
    capture = cv2.VideoCapture(str(_require(root / "phone" / "rgb.mp4", "main RGB video")))
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB))
    capture.release()
    rgb_times = np.asarray(json.loads(_require(root / "phone" / "rgb_times.json", "RGB timestamps").read_text())["times"]) + offset
    if len(frames) != len(rgb_times):
        raise SessionError(f"phone/rgb.mp4 has {len(frames)} frames but rgb_times.json has {len(rgb_times)} timestamps")
    depth = np.load(_require(root / "phone" / "depth.npz", "LiDAR depth"))
    return RawSession(
        rgb_times_s=rgb_times,
        rgb=np.asarray(frames, dtype=np.uint8),
        depth_times_s=depth["times"] + offset,
        depth_m=depth["depth_m"],
        pose_times_s=pose_times,
        world_T_camera=world_T_camera,
        phone_clock_offset_s=offset,
        **laptop,
    )
