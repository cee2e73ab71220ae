"""Convert recorded UMI-FT data into a LeRobotDataset v3 with the live recorder's exact features.

Sources (one episode each): a raw session folder (``lerobot_umift.recording.session``; its ``phone/``
may instead be an app export, read by ``sensors.iphone.export``, when there is no ``session.json`` or
it says ``"phone": "export"``), a folder of session folders, or the public pipeline's zarr replay
buffer (``zarr_source``). Every episode is
played through the same :class:`FrameAssembler` the live recorder uses (samples are pushed in time
order up to each frame time, then the frame is assembled), so alignment, the lossless wrench block
and the state vector are computed by one piece of code whichever way the data arrived.

A session without ``gripper_width.csv`` gets its width stream from the ArUco finger tags in its RGB.
A stream that stops mid-episode ends the episode: it is discarded with a warning, or kept up to the
dropout with ``keep_partial``; episodes already written are never touched.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lerobot_umift.data.dataset_card import write_dataset_card
from lerobot_umift.data.wrench_frames import PUBLIC_FRAMES, UMIFT_FRAMES, check_frames, write_wrench_frames
from lerobot_umift.data.dataset_features import handheld_dataset_features
from lerobot_umift.features import wrench_block_rows
from lerobot_umift.recording.assembler import (
    AssemblerConfig,
    FrameAssembler,
    HandheldFrame,
    StreamDropout,
    action_of,
    observation_of,
    public_camera_T_tcp,
    resize_rgbd,
)
from lerobot_umift.recording.replay import ReplaySource
from lerobot_umift.recording.session import RawSession, SessionError, read_laptop_streams, read_session

logger = logging.getLogger(__name__)


class ConversionError(ValueError):
    """The source cannot be converted; the message names the fix."""


class RootExistsError(ValueError):
    """A dataset ``--root`` that already exists: a dataset is never overwritten."""


def check_new_root(root: str | Path) -> None:
    """Refuse a dataset folder that already exists."""
    if Path(root).exists():
        raise RootExistsError(f"--root {root} already exists: choose a new folder (a dataset is never overwritten)")


@dataclass(frozen=True)
class ConvertConfig:
    """How to convert.

    Args:
        repo_id: dataset name (``user/name``).
        root: dataset folder to create (must not exist).
        fps: dataset frame rate (the recorder's default, 10).
        image_height / image_width: frame size (the recorder's default 240x320, the public live stream).
        task: the language instruction stored with every frame.
        keep_partial: keep an episode cut short by a stream dropout (up to the dropout) instead of discarding it.
        fill_missing_depth: a zarr episode without depth gets an all-zero depth map instead of an error.
        zarr_camera_T_tcp: transform applied to the zarr ``ts_pose_fb_0`` poses (identity: they are TCP poses).
        open_width_m / closed_width_m: known widths for the ArUco calibration of sessions without a width stream.
        width_calibration: an ArUco width calibration JSON (``WidthCalibration.save``) to use as is.
        width_clip: a video in which the gripper opens and closes fully, to calibrate from; without this
            or ``width_calibration`` each session without a width stream calibrates on its own frames.
        estimate_clock_offset: also estimate each session's residual phone clock offset from a shared
            event (a tap; see ``data.clock``) and report it (it is not applied).
        use_videos: store images as videos (as ``lerobot-record`` does by default).
        origin: the dataset card's first paragraph, where the demonstrations came from (empty: handheld
            sessions converted by ``umift convert``; ``umift sim-record`` names its expert and settings).
    """

    repo_id: str
    root: str
    fps: int = 10
    image_height: int = 240
    image_width: int = 320
    task: str = "handheld UMI-FT demonstration"
    keep_partial: bool = False
    fill_missing_depth: bool = False
    zarr_camera_T_tcp: tuple[tuple[float, ...], ...] = tuple(map(tuple, np.eye(4)))
    open_width_m: float = 0.11
    closed_width_m: float = 0.0
    width_calibration: str | None = None
    width_clip: str | None = None
    estimate_clock_offset: bool = False
    use_videos: bool = True
    origin: str = ""

    def __post_init__(self) -> None:
        if "/" not in self.repo_id:
            raise ValueError(f"repo_id must look like <user>/<name>, got {self.repo_id!r}")
        if self.fps <= 0 or self.image_height <= 0 or self.image_width <= 0:
            raise ValueError("fps, image_height and image_width must be positive")
        check_new_root(self.root)


@dataclass
class EpisodeReport:
    """What happened to one source episode."""

    name: str
    frames: int = 0
    force_samples: int = 0
    dropped_force_samples: int = 0
    clock_offset_s: float = 0.0
    estimated_offset: tuple[float, float] | None = None  # (residual offset s, correlation)
    kept: bool = True
    note: str = ""


@dataclass
class ConversionSummary:
    """Totals over the conversion."""

    episodes: list[EpisodeReport] = field(default_factory=list)

    @property
    def saved(self) -> list[EpisodeReport]:
        """Episodes written to the dataset."""
        return [e for e in self.episodes if e.kept]

    def lines(self) -> list[str]:
        """A short human-readable summary."""
        saved = self.saved
        offsets = sorted({round(e.clock_offset_s, 4) for e in saved})
        lines = [
            f"episodes: {len(saved)} saved, {len(self.episodes) - len(saved)} discarded",
            f"frames: {sum(e.frames for e in saved)}",
            f"force samples: {sum(e.force_samples for e in saved)} kept, {sum(e.dropped_force_samples for e in saved)} dropped",
            f"phone clock offset (s): {', '.join(f'{o:+.4f}' for o in offsets) or 'n/a'}",
        ]
        from lerobot_umift.data.clock import MIN_CORRELATION

        for e in self.episodes:
            if e.estimated_offset is not None:
                offset, correlation = e.estimated_offset
                trust = "" if correlation >= MIN_CORRELATION else " (no shared event: do not trust)"
                lines.append(f"  {e.name}: estimated residual phone clock offset {offset:+.3f} s, correlation {correlation:.2f}{trust}")
        lines += [f"  {e.name}: {e.note}" for e in self.episodes if e.note]
        return lines


# ---- sources ----
EpisodeLoader = Callable[[], tuple[RawSession, np.ndarray]]  # -> (session, camera_T_tcp)

SESSION_FILES = (
    ("session.json", "session metadata"),
    ("coinft_left.csv", "left CoinFT samples"),
    ("coinft_right.csv", "right CoinFT samples"),
    ("phone/poses.json", "ARKit poses"),
    ("phone/rgb.mp4", "main RGB video"),
    ("phone/rgb_times.json", "RGB timestamps"),
    ("phone/depth.npz", "LiDAR depth"),
)


def is_session_folder(path: Path) -> bool:
    """A raw session: ours (session.json) or CoinFT CSVs next to a phone export folder."""
    return (path / "session.json").exists() or ((path / "coinft_left.csv").exists() and (path / "phone").is_dir())


def uses_phone_export(path: Path) -> bool:
    """Whether phone/ is an app export: no session.json, or one that says ``"phone": "export"``."""
    import json

    meta_path = path / "session.json"
    if not meta_path.exists():
        return True
    try:
        return json.loads(meta_path.read_text()).get("phone") == "export"
    except (OSError, json.JSONDecodeError, AttributeError):
        return False  # read_session reports the broken file


def check_session_files(path: Path) -> None:
    """Fail before anything is written if a session lacks a stream (the readers check the contents)."""
    export = uses_phone_export(path)
    required = SESSION_FILES[1:3] + (("phone", "phone export folder"),) if export else SESSION_FILES
    for name, what in required:
        if not (path / name).exists():
            raise ConversionError(
                f"session {path} is missing {name} ({what}): copy it from the recording, or leave the session out of SOURCE"
            )


def load_session(path: Path) -> RawSession:
    """Read a session folder, whose phone/ is either our recorder's layout or an app export (see sensors.iphone.export)."""
    if not uses_phone_export(path):
        return read_session(path)
    import json

    from lerobot_umift.sensors.iphone.export import PhoneExportError, read_phone_export

    try:
        phone = read_phone_export(path / "phone")
    except PhoneExportError as error:
        raise ConversionError(f"session {path}: {error}") from None
    meta = json.loads((path / "session.json").read_text()) if (path / "session.json").exists() else {}
    offset = float(meta.get("phone_clock_offset_s", 0.0))
    try:
        laptop = read_laptop_streams(path)
    except SessionError as error:
        raise ConversionError(f"session {path}: {error}") from None
    return RawSession(
        rgb_times_s=phone.rgb_times_s + offset,
        rgb=phone.rgb,
        depth_times_s=phone.depth_times_s + offset,
        depth_m=phone.depth_m,
        pose_times_s=phone.pose_times_s + offset,
        world_T_camera=phone.world_T_camera,
        phone_clock_offset_s=offset,
        **laptop,
    )


def discover_episodes(source: str | Path, config: ConvertConfig) -> list[tuple[str, EpisodeLoader]]:
    """The episodes of ``source`` (loaded lazily, one at a time)."""
    from lerobot_umift.data.zarr_source import ZarrReplayBuffer, is_zarr_buffer

    path = Path(source)
    if not path.exists():
        raise ConversionError(f"{path} does not exist: pass a session folder, a folder of sessions, or a *.zarr replay buffer")
    if is_zarr_buffer(path):
        buffer = ZarrReplayBuffer(path)
        for i in range(len(buffer)):
            buffer.check_episode(i, fill_missing_depth=config.fill_missing_depth)
        camera_T_tcp = np.asarray(config.zarr_camera_T_tcp, dtype=float)
        return [
            (f"{path.name}/{name}", lambda i=i: (buffer.read_episode(i, fill_missing_depth=config.fill_missing_depth), camera_T_tcp))
            for i, name in enumerate(buffer.episode_names)
        ]
    if is_session_folder(path):
        sessions = [path]
    else:
        sessions = sorted(p for p in path.iterdir() if p.is_dir() and is_session_folder(p))
        if not sessions:
            raise ConversionError(
                f"{path} holds no session (no session.json in it or its sub-folders) and is not a zarr buffer (no .zgroup): "
                "point SOURCE at a folder written by the handheld recorder or at the public pipeline's *.zarr"
            )
    for session_path in sessions:
        check_session_files(session_path)
    return [(p.name, lambda p=p: (load_session(p), public_camera_T_tcp())) for p in sessions]


def width_calibration_for(frames, config: ConvertConfig):
    """The ArUco calibration a session without a width stream uses, and where it came from."""
    from lerobot_umift.sensors.aruco import ArucoWidthEstimator, WidthCalibration

    if config.width_calibration:
        return WidthCalibration.load(config.width_calibration), f"calibration {config.width_calibration}"
    estimator = ArucoWidthEstimator()
    if config.width_clip:
        from lerobot_umift.sensors.iphone.export import PhoneExportError, read_video

        try:
            frames, source = read_video(Path(config.width_clip)), f"clip {config.width_clip}"
        except PhoneExportError as error:
            raise ConversionError(str(error)) from None
    else:
        source = "self-calibrated on the session's own open/close"
    try:
        calibration = estimator.calibrate_from_clip(frames, closed_width_m=config.closed_width_m, open_width_m=config.open_width_m)
    except ValueError as error:
        raise ConversionError(
            f"the session has no gripper_width.csv and ArUco width calibration failed: {error}. "
            "Add gripper_width.csv (timestamp,width_m), pass --width-calibration / --width-clip, or make sure both "
            "finger tags (4x4_50 ids 0 and 1) are visible"
        ) from None
    return calibration, source


def ensure_width_stream(session: RawSession, config: ConvertConfig) -> str:
    """Give ``session`` a width stream from its ArUco tags if it has none; returns a note for the summary."""
    if len(session.width_times_s):
        return ""
    from lerobot_umift.sensors.aruco import ArucoWidthEstimator, widths_from_frames

    calibration, source = width_calibration_for(session.rgb, config)
    estimator = ArucoWidthEstimator(calibration=calibration)
    session.width_times_s, session.width_m = widths_from_frames(estimator, session.rgb_times_s, session.rgb)
    if not len(session.width_times_s):
        raise ConversionError("no RGB frame of the session shows both finger tags: add gripper_width.csv (timestamp,width_m)")
    return f"width from ArUco tags ({source}); {estimator.missed} of {estimator.frames} frames without both tags"


def progress_over(episodes, progress: bool):
    """An outer progress bar over episodes."""
    from tqdm import tqdm

    return tqdm(episodes, desc="episodes", unit="episode", disable=not progress)


# ---- frames ----
def frame_times(session: RawSession, fps: int) -> np.ndarray:
    """Frame times: from one frame period after every stream has started, to where every stream still has data."""
    period = 1.0 / fps
    starts = [times[0] for times in (session.rgb_times_s, session.depth_times_s, session.pose_times_s, session.width_times_s, session.wrench_times_s)]
    first = max(starts) + period
    count = int(np.floor((session.end_s - first) * fps + 1e-6)) + 1
    return first + np.arange(max(count, 0)) / fps


def assemble_episode(session: RawSession, camera_T_tcp: np.ndarray, config: ConvertConfig, report: EpisodeReport) -> Iterator[HandheldFrame]:
    """Yield the episode's frames (resized to the dataset size); raises StreamDropout at a gap."""
    assembler = FrameAssembler(AssemblerConfig(fps=float(config.fps), camera_T_tcp=tuple(map(tuple, camera_T_tcp))))
    feeder = ReplaySource(session, assembler, loop=False)
    times = frame_times(session, config.fps)
    if not len(times):
        raise ConversionError(f"the session is shorter than one frame period at {config.fps} fps: nothing to convert")
    wrench_times = session.wrench_times_s
    for time_s in times:
        feeder.push_until(time_s)
        frame = assembler.assemble(float(time_s))
        frame.rgb, frame.depth_m = resize_rgbd(frame.rgb, frame.depth_m, config.image_height, config.image_width)
        report.frames += 1
        report.force_samples = assembler.wrench_samples_in_blocks
        # Every sample between the first block's start and this frame belongs in some block.
        span = np.count_nonzero((wrench_times > times[0] - 1.0 / config.fps) & (wrench_times <= time_s))
        report.dropped_force_samples = int(span - assembler.wrench_samples_in_blocks)
        yield frame


def convert(sources: list[str | Path], config: ConvertConfig, progress: bool = True) -> ConversionSummary:
    """Convert every episode of ``sources`` into one new dataset at ``config.root``."""
    frames = {str(source): source_wrench_frames(source) for source in sources}
    if len(set(frames.values())) > 1:
        public = [s for s, f in frames.items() if f == PUBLIC_FRAMES]
        others = [s for s, f in frames.items() if f != PUBLIC_FRAMES]
        raise ConversionError(
            f"the sources mix the public pipeline's zarr buffers ({', '.join(public)}: wrenches in its sensor frames) with "
            f"handheld sessions ({', '.join(others)}: this project's frames); labels need one set per dataset, so convert "
            "them into two datasets (two --root folders)"
        )
    episodes = [episode for source in sources for episode in discover_episodes(source, config)]
    return write_episodes(episodes, config, progress, wrench_frames=next(iter(frames.values()), UMIFT_FRAMES))


def source_wrench_frames(source: str | Path) -> str:
    """The sensor frames of a source's wrenches: the public pipeline's for a zarr buffer, this project's otherwise."""
    from lerobot_umift.data.zarr_source import is_zarr_buffer

    return PUBLIC_FRAMES if is_zarr_buffer(source) else UMIFT_FRAMES


def write_episode(dataset, features: dict, load: EpisodeLoader, config: ConvertConfig, report: EpisodeReport, progress: bool) -> None:
    """Load, assemble and save (or discard, see ``keep_partial``) one episode into ``dataset``, filling ``report``."""
    from lerobot.utils.feature_utils import build_dataset_frame
    from tqdm import tqdm

    session, camera_T_tcp = load()
    report.clock_offset_s = session.phone_clock_offset_s
    if config.estimate_clock_offset:
        from lerobot_umift.data.clock import estimate_phone_offset_s

        report.estimated_offset = estimate_phone_offset_s(session)
    report.note = ensure_width_stream(session, config)
    expected = len(frame_times(session, config.fps))
    bar = tqdm(total=expected, desc=report.name, unit="frame", disable=not progress, leave=False)
    try:
        for frame in assemble_episode(session, camera_T_tcp, config, report):
            observation = build_dataset_frame(features, observation_of(frame, config.fps), "observation")
            action = build_dataset_frame(features, action_of(frame), "action")
            dataset.add_frame({**observation, **action, "task": config.task})
            bar.update(1)
    except StreamDropout as error:
        if config.keep_partial and report.frames > 0:
            report.note = f"partial episode kept ({report.frames} frames): {error}"
            logger.warning("%s: %s", report.name, report.note)
        else:
            report.kept = False
            report.note = f"discarded ({report.frames} frames; --keep-partial keeps them): {error}"
            logger.warning("%s: %s", report.name, report.note)
            dataset.clear_episode_buffer()
    finally:
        bar.close()
    if report.kept:
        dataset.save_episode()


def write_episodes(
    episodes: list[tuple[str, EpisodeLoader]], config: ConvertConfig, progress: bool = True, wrench_frames: str = UMIFT_FRAMES
) -> ConversionSummary:
    """Write episodes (name, loader of (session, camera_T_tcp)) as one new dataset at ``config.root``.

    The one writer of handheld-format datasets besides ``lerobot-record`` itself: the converter and
    ``umift sim-record`` both come through here, so every dataset has the live recorder's features.
    ``wrench_frames`` names the sensor frames of the wrenches (``data.wrench_frames``); it is
    recorded in the dataset's ``meta/`` for ``umift label``.
    """
    check_frames(wrench_frames)
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features = handheld_dataset_features(config.fps, config.image_height, config.image_width, config.use_videos)
    summary = ConversionSummary()
    dataset = LeRobotDataset.create(
        config.repo_id, config.fps, root=config.root, robot_type="umi_ft_handheld", features=features, use_videos=config.use_videos
    )
    try:
        for name, load in (progress_over(episodes, progress) if len(episodes) > 1 else episodes):
            report = EpisodeReport(name)
            try:
                write_episode(dataset, features, load, config, report, progress)
            except (SessionError, ConversionError) as error:
                raise ConversionError(f"{name}: {error}") from None
            # Counted once it is written (or deliberately discarded): a failure above leaves the card's count true.
            summary.episodes.append(report)
    finally:
        dataset.finalize()
        # also when a loader stops the run: the card then describes the episodes written before
        write_wrench_frames(config.root, wrench_frames)
        write_dataset_card(Path(config.root), config, summary, wrench_block_rows(config.fps), wrench_frames)
    return summary
