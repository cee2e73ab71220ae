"""Which sensor frames a dataset's finger wrenches are in, kept beside LeRobot's metadata.

The wrench features hold each finger's wrench in its own sensor frame, and the labels need the
sensor-to-TCP transforms of those frames (SPEC 4/5). Two sets exist:

- ``umift``: this project's mounts (:meth:`FingerGeometry.umift_mounts`, grasp axis ``Fz``), the
  frames of ``lerobot-record --robot.type=umi_ft_handheld``, converted handheld sessions and
  ``umift sim-record``;
- ``public``: the public UMI-FT training pipeline's frames (:meth:`FingerGeometry.public_pipeline`,
  grasp axis ``Fy``, in that pipeline's tool frame), the frames of its zarr replay buffers.

Labelling one with the other's transforms gives wrong labels without any error (a squeeze reads
as no grasp force, a push along the tool as a squeeze), so ``umift convert`` writes the set into
``meta/umift_wrench_frames.json`` and ``umift label`` reads it. A dataset without the file (a
``lerobot-record`` recording) is in the ``umift`` frames.
"""

from __future__ import annotations

import json
from pathlib import Path

from lerobot_umift.control.fingers import FingerGeometry

WRENCH_FRAMES_PATH = Path("meta") / "umift_wrench_frames.json"
UMIFT_FRAMES = "umift"
PUBLIC_FRAMES = "public"
WRENCH_FRAMES = (UMIFT_FRAMES, PUBLIC_FRAMES)
AUTO = "auto"

_DESCRIPTIONS = {
    UMIFT_FRAMES: "this project's sensor mounts (lerobot_umift.control.fingers.FingerGeometry.umift_mounts)",
    PUBLIC_FRAMES: "the public UMI-FT training pipeline's sensor frames (SPEC 4; FingerGeometry.public_pipeline)",
}


class WrenchFramesError(ValueError):
    """A dataset's wrench-frame record is unreadable, or the frames asked for are unknown."""


def check_frames(frames: str) -> str:
    """``frames`` if it names a known set; raises otherwise."""
    if frames not in WRENCH_FRAMES:
        raise WrenchFramesError(f"unknown wrench frames {frames!r}: choose one of {', '.join(WRENCH_FRAMES)}")
    return frames


def finger_geometry(frames: str) -> FingerGeometry:
    """The sensor-to-TCP geometry of the named frames."""
    return FingerGeometry.public_pipeline() if check_frames(frames) == PUBLIC_FRAMES else FingerGeometry()


def write_wrench_frames(root: str | Path, frames: str) -> Path:
    """Record that the dataset at ``root`` holds its wrenches in ``frames``; returns the file written."""
    path = Path(root) / WRENCH_FRAMES_PATH
    path.parent.mkdir(parents=True, exist_ok=True)
    record = {"wrench_frames": check_frames(frames), "description": _DESCRIPTIONS[frames]}
    path.write_text(json.dumps(record, indent=2) + "\n")
    return path


def recorded_wrench_frames(root: str | Path) -> str | None:
    """The frames recorded for the dataset at ``root``, or None when it has no record."""
    path = Path(root) / WRENCH_FRAMES_PATH
    if not path.exists():
        return None
    try:
        frames = json.loads(path.read_text())["wrench_frames"]
    except (json.JSONDecodeError, KeyError, TypeError) as error:
        raise WrenchFramesError(
            f"{path} is not a wrench-frame record ({error}): write it again with "
            f'{{"wrench_frames": "umift"}} or {{"wrench_frames": "public"}}, whichever frames the wrenches are in'
        ) from None
    try:
        return check_frames(frames)
    except WrenchFramesError as error:
        raise WrenchFramesError(f"{path}: {error}") from None


def resolve_wrench_frames(requested: str, root: str | Path) -> tuple[str, str | None]:
    """(frames to use, frames recorded at ``root`` or None): ``auto`` takes the record, else ``umift``."""
    recorded = recorded_wrench_frames(root)
    if requested == AUTO:
        return recorded or UMIFT_FRAMES, recorded
    return check_frames(requested), recorded
