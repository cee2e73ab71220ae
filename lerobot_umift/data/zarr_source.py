"""Read the public UMI-FT pipeline's processed replay buffer (zarr format 2, SPEC 3) as raw sessions.

Two layouts are accepted:

- per-episode groups (the public post-processing output): ``data/episode_<i>/<array>``;
- one flat buffer: ``data/<array>`` with cumulative episode ends in ``meta/episode_<stream>0_len``
  (``rgb``, ``robot``, ``gripper``, ``wrench``, ``depth``).

Arrays per episode (``*_time_stamps_*`` in seconds, wall clock; ``(N, 1)`` or ``(N,)``):
``rgb_0`` (N, H, W, 3) uint8 + ``rgb_time_stamps_0``; ``ts_pose_fb_0`` (K, 7) pose7 +
``robot_time_stamps_0`` (defaults to the RGB times: the public pipeline has one pose per RGB
frame); ``gripper_0`` (width, m) + ``gripper_time_stamps_0``; ``wrench_left_0`` / ``wrench_right_0``
(P, 6), in the finger sensor frames, + ``wrench_time_stamps_left_0`` / ``_right_0`` or a shared
``wrench_time_stamps_0``; ``depth_0`` (M, H, W[, 1]) metres + ``depth_time_stamps_0``.

``ts_pose_fb_0`` is the pose the public training code reads as the end-effector pose, so it is
taken as world_T_tcp; if yours is the camera's pose, ``umift convert --zarr-poses camera`` (or
``ConvertConfig.zarr_camera_T_tcp``) applies the phone mount's camera-to-TCP transform.
Images compressed with imagecodecs' numcodecs (JPEG XL in the public pipeline) need
``pip install imagecodecs``; they are registered automatically when it is installed.
"""

from __future__ import annotations

import logging
import re
from pathlib import Path

import numpy as np

from lerobot_umift.geometry import pose7_to_matrix
from lerobot_umift.recording.session import RawSession, SessionError

logger = logging.getLogger(__name__)

# The slowest stream (the 10 Hz ultrawide; SPEC 3) has samples 0.1 s apart: a median step beyond
# this is a stamp in other units (milliseconds), which would otherwise read as a silent stream.
MAX_SAMPLE_STEP_S = 1.0

FLAT_ENDS = {"rgb": "episode_rgb0_len", "robot": "episode_robot0_len", "gripper": "episode_gripper0_len", "wrench": "episode_wrench0_len", "depth": "episode_depth0_len"}


class ZarrSourceError(SessionError):
    """A replay buffer that cannot be converted; the message names the missing array and the fix."""


def resample_right_finger(
    left_times: np.ndarray, left: np.ndarray, right_times: np.ndarray, right: np.ndarray, where: str = "episode"
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The right finger's wrenches at the left's times by nearest EARLIER sample (SPEC 3).

    Left samples from before the right finger's first one have no right sample to pair with and
    are left out (with a warning), never paired with a later one. Returns (times, left, right).
    """
    index = np.searchsorted(right_times, left_times, side="right") - 1
    paired = index >= 0
    if not paired.any():
        raise ZarrSourceError(
            f"{where}: the right finger's wrench stamps all come after the left's ({right_times[0]:.3f} s > "
            f"{left_times[-1]:.3f} s): check that both wrench_time_stamps arrays are on one clock"
        )
    if not paired.all():
        logger.warning(
            "%s: %d left-finger samples before the right finger's first one (%.3f s) left out",
            where, int((~paired).sum()), float(right_times[0]),
        )
    return left_times[paired], left[paired], right[index[paired]]


def _register_image_codecs() -> None:
    try:
        import imagecodecs.numcodecs

        imagecodecs.numcodecs.register_codecs()
    except ImportError:
        pass


def is_zarr_buffer(path: str | Path) -> bool:
    """Whether ``path`` looks like a zarr v2 group (a folder with ``.zgroup``, or a ``.zarr.zip``)."""
    path = Path(path)
    return (path.is_dir() and (path / ".zgroup").exists()) or path.name.endswith(".zarr.zip")


def _open(path: Path):
    import zarr

    _register_image_codecs()
    if path.name.endswith(".zip"):
        store = zarr.storage.ZipStore(str(path), mode="r")
        return zarr.open_group(store=store, mode="r")
    return zarr.open_group(str(path), mode="r")


def _episode_key(name: str) -> int:
    match = re.fullmatch(r"episode_(\d+)", name)
    return int(match.group(1)) if match else -1


class ZarrReplayBuffer:
    """Episodes of a replay buffer, each readable as a :class:`RawSession`."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self.root = _open(self.path)
        except Exception as error:  # zarr raises several types for a non-group path
            raise ZarrSourceError(f"{self.path} is not a zarr replay buffer ({error}); expected a folder with data/ and meta/") from None
        if "data" not in self.root:
            raise ZarrSourceError(f"{self.path} has no data/ group: is it the processed replay buffer (the *.zarr of the public pipeline)?")
        data = self.root["data"]
        groups = sorted((name for name in data.group_keys() if _episode_key(name) >= 0), key=_episode_key)
        self.flat = not groups
        if self.flat:
            meta = self.root["meta"] if "meta" in self.root else None
            if meta is None or FLAT_ENDS["rgb"] not in meta:
                raise ZarrSourceError(
                    f"{self.path} has neither data/episode_<i>/ groups nor meta/{FLAT_ENDS['rgb']}: re-run the public "
                    "post-processing so episodes can be told apart"
                )
            self._ends = {stream: np.asarray(meta[name][:], dtype=np.int64).reshape(-1) for stream, name in FLAT_ENDS.items() if name in meta}
            self.episode_names = [f"episode_{i}" for i in range(len(self._ends["rgb"]))]
        else:
            self.episode_names = groups

    def __len__(self) -> int:
        return len(self.episode_names)

    def _arrays(self, index: int):
        """A mapping name -> lazy array slice for one episode."""
        if not self.flat:
            return self.root["data"][self.episode_names[index]], lambda name, stream: slice(None)
        ends = self._ends

        def rows(name: str, stream: str) -> slice:
            if stream not in ends:
                raise ZarrSourceError(f"{self.path}: meta/{FLAT_ENDS[stream]} is missing, needed to split data/{name} into episodes")
            stop = int(ends[stream][index])
            start = int(ends[stream][index - 1]) if index else 0
            return slice(start, stop)

        return self.root["data"], rows

    def check_episode(self, index: int, fill_missing_depth: bool = False) -> None:
        """Raise :class:`ZarrSourceError` naming the first missing array of episode ``index`` (reads nothing)."""
        group, _ = self._arrays(index)
        where = f"{self.path}/data/{self.episode_names[index]}" if not self.flat else f"{self.path}/data"
        fix = "re-export the episode with the public post-processing (it writes rgb, pose, gripper and wrench arrays)"
        for name in ("rgb_0", "rgb_time_stamps_0", "ts_pose_fb_0", "gripper_0", "wrench_left_0", "wrench_right_0"):
            if name not in group:
                raise ZarrSourceError(f"{where} has no {name}: {fix}")
        if "wrench_time_stamps_0" not in group and not {"wrench_time_stamps_left_0", "wrench_time_stamps_right_0"} <= set(group.array_keys()):
            raise ZarrSourceError(f"{where} has no wrench time stamps (wrench_time_stamps_left_0/_right_0 or wrench_time_stamps_0): {fix}")
        if not fill_missing_depth and not ("depth_0" in group and "depth_time_stamps_0" in group):
            raise ZarrSourceError(
                f"{where} has no depth_0 / depth_time_stamps_0: export with depth, or pass --fill-missing-depth "
                "to store an all-zero depth map (no LiDAR return) in its place"
            )

    def read_episode(self, index: int, fill_missing_depth: bool = False) -> RawSession:
        """Episode ``index`` as a raw session (poses as world_T_tcp, see the module note)."""
        group, rows = self._arrays(index)
        where = f"{self.path}/data/{self.episode_names[index]}" if not self.flat else f"{self.path}/data (episode {index})"

        def read(name: str, stream: str, required: str | None = None) -> np.ndarray | None:
            if name not in group:
                if required is None:
                    return None
                raise ZarrSourceError(f"{where} has no {name}: {required}")
            try:
                return np.asarray(group[name][rows(name, stream)])
            except ValueError as error:
                if "codec" in str(error).lower():
                    raise ZarrSourceError(f"{where}/{name} uses a codec that is not installed ({error}): pip install imagecodecs") from None
                raise

        def times(name: str, stream: str, required: str | None = None) -> np.ndarray | None:
            values = read(name, stream, required)
            if values is None:
                return None
            values = values.astype(float).reshape(-1)
            step = float(np.median(np.diff(values))) if len(values) > 2 else 0.0
            if step > MAX_SAMPLE_STEP_S:
                raise ZarrSourceError(
                    f"{where}/{name}: samples {step:g} apart; time stamps must be in seconds (every stream runs at "
                    f"10 Hz or more): divide milliseconds by 1000 (nanoseconds by 1e9) and export again"
                )
            return values

        fix = "re-export the episode with the public post-processing (it writes rgb, pose, gripper and wrench arrays)"
        rgb = read("rgb_0", "rgb", fix)
        rgb_times = times("rgb_time_stamps_0", "rgb", fix)
        pose7 = read("ts_pose_fb_0", "robot", fix)
        pose_times = times("robot_time_stamps_0", "robot")
        if pose_times is None:
            pose_times = rgb_times
        gripper = read("gripper_0", "gripper", fix + "; or delete gripper arrays to use ArUco widths via a raw session")
        gripper_times = times("gripper_time_stamps_0", "gripper")
        if gripper_times is None:
            gripper_times = rgb_times
        left = read("wrench_left_0", "wrench", fix).astype(float)
        right = read("wrench_right_0", "wrench", fix).astype(float)
        left_times = times("wrench_time_stamps_left_0", "wrench")
        right_times = times("wrench_time_stamps_right_0", "wrench")
        shared = times("wrench_time_stamps_0", "wrench")
        left_times = left_times if left_times is not None else shared
        right_times = right_times if right_times is not None else shared
        if left_times is None or right_times is None:
            raise ZarrSourceError(f"{where} has no wrench time stamps (wrench_time_stamps_left_0/_right_0 or wrench_time_stamps_0): {fix}")
        depth = read("depth_0", "depth")
        depth_times = times("depth_time_stamps_0", "depth")
        if depth is None or depth_times is None:
            if not fill_missing_depth:
                raise ZarrSourceError(
                    f"{where} has no depth_0 / depth_time_stamps_0: export with depth, or pass --fill-missing-depth "
                    "to store an all-zero depth map (no LiDAR return) in its place"
                )
            depth = np.zeros((len(rgb), *rgb.shape[1:3]), dtype=np.float32)
            depth_times = rgb_times
        if depth.ndim == 4:
            depth = depth[..., 0]
        for name, values, stamps in (("rgb_0", rgb, rgb_times), ("ts_pose_fb_0", pose7, pose_times), ("gripper_0", gripper, gripper_times),
                                     ("wrench_left_0", left, left_times), ("wrench_right_0", right, right_times), ("depth_0", depth, depth_times)):
            if len(values) != len(stamps):
                raise ZarrSourceError(f"{where}/{name} has {len(values)} rows but its time stamps have {len(stamps)}: the export is truncated")
        # One wrench time line for both fingers: the right finger resampled at the left's times by
        # nearest-earlier sample, as everything else is aligned (SPEC 3).
        if not np.array_equal(left_times, right_times):
            left_times, left, right = resample_right_finger(left_times, left, right_times, right, where)
        return RawSession(
            rgb_times_s=rgb_times,
            rgb=np.asarray(rgb, dtype=np.uint8),
            depth_times_s=depth_times,
            depth_m=np.asarray(depth, dtype=np.float32),
            pose_times_s=pose_times,
            world_T_camera=pose7_to_matrix(np.asarray(pose7, dtype=float)),
            wrench_times_s=left_times,
            wrench_left=left,
            wrench_right=right,
            width_times_s=gripper_times,
            width_m=np.asarray(gripper, dtype=float).reshape(-1),
        )


def write_replay_buffer(path: str | Path, sessions: list[RawSession], world_T_tcp: list[np.ndarray] | None = None) -> Path:
    """Write sessions in the per-episode layout (for tests and for round trips); poses are taken as given."""
    import zarr

    from lerobot_umift.geometry import matrix_to_pose7

    root = zarr.open_group(str(path), mode="w")
    data, meta = root.create_group("data"), root.create_group("meta")
    for i, session in enumerate(sessions):
        group = data.create_group(f"episode_{i}")
        poses = world_T_tcp[i] if world_T_tcp is not None else session.world_T_camera
        column = lambda t: np.asarray(t, dtype=np.float64).reshape(-1, 1)  # noqa: E731
        group.create_dataset("rgb_0", data=session.rgb, chunks=(1, *session.rgb.shape[1:]))
        group.create_dataset("rgb_time_stamps_0", data=column(session.rgb_times_s))
        group.create_dataset("ts_pose_fb_0", data=matrix_to_pose7(poses))
        group.create_dataset("robot_time_stamps_0", data=column(session.pose_times_s))
        group.create_dataset("gripper_0", data=np.asarray(session.width_m, dtype=np.float64).reshape(-1, 1))
        group.create_dataset("gripper_time_stamps_0", data=column(session.width_times_s))
        group.create_dataset("depth_0", data=session.depth_m.astype(np.float32), chunks=(1, *session.depth_m.shape[1:]))
        group.create_dataset("depth_time_stamps_0", data=column(session.depth_times_s))
        for finger, wrench in (("left", session.wrench_left), ("right", session.wrench_right)):
            group.create_dataset(f"wrench_{finger}_0", data=np.asarray(wrench, dtype=np.float64))
            group.create_dataset(f"wrench_time_stamps_{finger}_0", data=column(session.wrench_times_s))
        meta.create_dataset(f"episode_{i}_len", data=np.array([len(session.rgb)]))
    return Path(path)
