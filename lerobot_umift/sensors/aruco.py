"""Gripper width from the two ArUco tags on the fingers (SPEC 3: dictionary 4x4_50, 16 mm tags).

The raw measurement is the image distance (pixels) between the two tag centres, each the mean of
its four sub-pixel corners. The fingers slide along one line at a fixed distance from the phone, so
under a pinhole camera that distance is affine in the finger width; two known widths (fully open and
fully closed, from an open/close clip) fix the line. Pixel centres are used rather than each tag's
PnP pose: a 16 mm tag spans 15-25 px at 320x240, where the PnP depth is only good to a few percent
(2 mm of width), while the centres are good to about 0.2 px (0.1 mm). :meth:`ArucoWidthEstimator.tag_centres_m`
gives the metric tag positions when intrinsics are known. Run it on the full-resolution video when
there is one: the tags must span at least about 15 px to be detected reliably.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np

DICTIONARY_NAME = "DICT_4X4_50"


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels (no distortion: the main iPhone camera is rectified by ARKit)."""

    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        if not (self.fx > 0 and self.fy > 0):
            raise ValueError(f"CameraIntrinsics fx and fy must be positive, got fx={self.fx}, fy={self.fy}")

    @classmethod
    def from_fov(cls, width_px: int, height_px: int, horizontal_fov_deg: float = 80.0) -> CameraIntrinsics:
        """Square pixels, centred principal point; SPEC 3: the main camera has about 80 degrees horizontal FoV."""
        if not 0 < horizontal_fov_deg < 180:
            raise ValueError(f"horizontal_fov_deg must lie in (0, 180), got {horizontal_fov_deg}")
        focal = (width_px / 2) / math.tan(math.radians(horizontal_fov_deg) / 2)
        return cls(focal, focal, width_px / 2, height_px / 2)

    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class WidthCalibration:
    """``width_m = closed_width_m + (distance_px - closed_distance_px) * slope`` through two known points.

    Args:
        closed_distance_px / open_distance_px: tag-centre image distances measured fully closed / open.
        closed_width_m / open_width_m: the known finger widths at those two states.
    """

    closed_distance_px: float
    open_distance_px: float
    closed_width_m: float = 0.0
    # the WSG 50-110 opens 0..110 mm (its datasheet; the "110" of its name), and the handheld matches it:
    # measure your own fully open width if the fingers differ
    open_width_m: float = 0.11

    def __post_init__(self) -> None:
        if not self.open_distance_px - self.closed_distance_px > 1.0:
            raise ValueError(
                f"WidthCalibration open_distance_px ({self.open_distance_px:.1f}) must exceed closed_distance_px "
                f"({self.closed_distance_px:.1f}) by at least 1 px: did the clip open and close the gripper fully?"
            )
        if not self.open_width_m > self.closed_width_m >= 0:
            raise ValueError(f"WidthCalibration needs open_width_m > closed_width_m >= 0, got {self.open_width_m}, {self.closed_width_m}")

    def save(self, path: str | Path) -> Path:
        """Write the calibration as JSON."""
        path = Path(path)
        path.write_text(json.dumps({"format": "umift-aruco-width", **asdict(self)}, indent=2))
        return path

    @classmethod
    def load(cls, path: str | Path) -> WidthCalibration:
        """Read a calibration written by :meth:`save`."""
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as error:
            raise ValueError(f"cannot read the ArUco width calibration {path}: {error}") from None
        if data.pop("format", None) != "umift-aruco-width":
            raise ValueError(f"{path} is not an ArUco width calibration (written by WidthCalibration.save)")
        return cls(**data)

    def width_m(self, distance_px: float | np.ndarray) -> float | np.ndarray:
        """Finger width for a tag-centre image distance."""
        slope = (self.open_width_m - self.closed_width_m) / (self.open_distance_px - self.closed_distance_px)
        return self.closed_width_m + (np.asarray(distance_px) - self.closed_distance_px) * slope


@dataclass(frozen=True)
class ArucoWidthConfig:
    """Which tags to look for.

    Args:
        left_id / right_id: tag ids on the left and right fingers (4x4_50 dictionary).
        tag_size_m: printed tag side (SPEC 3: 16 mm).
    """

    left_id: int = 0
    right_id: int = 1
    tag_size_m: float = 0.016

    def __post_init__(self) -> None:
        for name in ("left_id", "right_id"):
            if not 0 <= getattr(self, name) < 50:
                raise ValueError(f"ArucoWidthConfig.{name} must be a 4x4_50 tag id in 0..49, got {getattr(self, name)}")
        if self.left_id == self.right_id:
            raise ValueError("ArucoWidthConfig.left_id and right_id must differ")
        if not self.tag_size_m > 0:
            raise ValueError(f"ArucoWidthConfig.tag_size_m must be positive, got {self.tag_size_m}")


def aruco_dictionary():
    """The 4x4_50 dictionary."""
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, DICTIONARY_NAME))


class ArucoWidthEstimator:
    """Detects the finger tags in an RGB frame and measures their centre distance (and width, once calibrated)."""

    def __init__(self, intrinsics: CameraIntrinsics | None = None, config: ArucoWidthConfig | None = None, calibration: WidthCalibration | None = None) -> None:
        self.intrinsics = intrinsics or CameraIntrinsics.from_fov(320, 240)
        self.config = config or ArucoWidthConfig()
        self.calibration = calibration
        parameters = cv2.aruco.DetectorParameters()
        # Sub-pixel corners: a 16 mm tag spans few pixels at 320x240, and width error scales with corner error.
        parameters.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        self._detector = cv2.aruco.ArucoDetector(aruco_dictionary(), parameters)
        half = self.config.tag_size_m / 2
        # IPPE_SQUARE's required corner order: top-left, top-right, bottom-right, bottom-left.
        self._object_points = np.array([[-half, half, 0], [half, half, 0], [half, -half, 0], [-half, -half, 0]], dtype=np.float64)
        self.frames = 0
        self.missed = 0

    def _detect(self, rgb: np.ndarray) -> list[tuple[int, np.ndarray]]:
        image = np.asarray(rgb, dtype=np.uint8)
        gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
        corners, ids, _ = self._detector.detectMarkers(gray)
        if ids is None:
            return []
        return [(int(tag_id), tag_corners.reshape(4, 2).astype(np.float64)) for tag_corners, tag_id in zip(corners, ids.reshape(-1))]

    def tag_centres_px(self, rgb: np.ndarray) -> dict[int, np.ndarray]:
        """Image centres (px) of the tags seen in ``rgb`` (H, W, 3) uint8, by id."""
        return {tag_id: corners.mean(axis=0) for tag_id, corners in self._detect(rgb)}

    def tag_centres_m(self, rgb: np.ndarray) -> dict[int, np.ndarray]:
        """Camera-frame centres (m) of the tags seen in ``rgb``, by id (PnP on each tag; see the module note on accuracy)."""
        centres: dict[int, np.ndarray] = {}
        matrix = self.intrinsics.matrix()
        for tag_id, tag_corners in self._detect(rgb):
            ok, _, translation = cv2.solvePnP(self._object_points, tag_corners, matrix, None, flags=cv2.SOLVEPNP_IPPE_SQUARE)
            if ok:
                centres[tag_id] = translation.reshape(3)
        return centres

    def distance_px(self, rgb: np.ndarray) -> float | None:
        """Image distance between the two finger tags' centres, or None when either is not visible."""
        self.frames += 1
        centres = self.tag_centres_px(rgb)
        left, right = centres.get(self.config.left_id), centres.get(self.config.right_id)
        if left is None or right is None:
            self.missed += 1
            return None
        return float(np.linalg.norm(left - right))

    def width_m(self, rgb: np.ndarray) -> float | None:
        """Calibrated finger width, or None when a tag is not visible."""
        if self.calibration is None:
            raise RuntimeError("ArucoWidthEstimator has no calibration: call calibrate_from_clip() with an open/close clip first")
        distance = self.distance_px(rgb)
        return None if distance is None else float(self.calibration.width_m(distance))

    def calibrate_from_clip(
        self, frames, closed_width_m: float = 0.0, open_width_m: float = 0.11, percentile: float = 2.0
    ) -> WidthCalibration:
        """Fit the linear calibration from a clip in which the gripper opens fully and closes fully.

        The robust extremes (``percentile`` and ``100 - percentile`` of the measured distances) are
        taken as the closed and open states, so one misdetected frame does not move the line.
        """
        distances = [d for d in (self.distance_px(frame) for frame in frames) if d is not None]
        if len(distances) < 2:
            raise ValueError(
                f"the calibration clip shows both finger tags (ids {self.config.left_id}, {self.config.right_id}) in "
                f"{len(distances)} frame(s): record a clip where both tags stay visible while the gripper opens and closes"
            )
        closed, opened = np.percentile(distances, [percentile, 100 - percentile])
        self.calibration = WidthCalibration(float(closed), float(opened), closed_width_m, open_width_m)
        return self.calibration


def widths_from_frames(estimator: ArucoWidthEstimator, times_s: np.ndarray, frames) -> tuple[np.ndarray, np.ndarray]:
    """A width stream from RGB frames: (times, widths) of the frames where both tags were seen."""
    kept_times, widths = [], []
    for time_s, frame in zip(np.asarray(times_s, dtype=float), frames):
        width = estimator.width_m(frame)
        if width is not None:
            kept_times.append(time_s)
            widths.append(width)
    return np.asarray(kept_times, dtype=float), np.asarray(widths, dtype=np.float32)


def render_tag_scene(
    intrinsics: CameraIntrinsics,
    size_hw: tuple[int, int],
    tag_centres_m: dict[int, np.ndarray],
    tag_size_m: float = 0.016,
    background: int = 200,
    supersample: int = 4,
) -> np.ndarray:
    """A synthetic RGB image of fronto-parallel tags at camera-frame positions (pinhole projection).

    For tests and demos: each tag (with its one-cell white quiet zone) is warped onto the image by
    the homography of its projected corners, rendered at ``supersample`` times the resolution and
    downsampled, which gives the soft edges of a real camera.
    """
    height, width = size_hw
    scale = supersample
    image = np.full((height * scale, width * scale), background, dtype=np.uint8)
    # Pixel-centre convention at both resolutions: low-res u maps to high-res scale * (u + 0.5) - 0.5.
    to_high_res = np.array([[scale, 0, (scale - 1) / 2], [0, scale, (scale - 1) / 2], [0, 0, 1]], dtype=float)
    matrix = to_high_res @ intrinsics.matrix()
    dictionary = aruco_dictionary()
    cells = 6  # 4x4 data + 1 black border each side
    for tag_id, centre in tag_centres_m.items():
        marker = cv2.aruco.generateImageMarker(dictionary, tag_id, cells * 40)
        quiet = 40
        marker = cv2.copyMakeBorder(marker, quiet, quiet, quiet, quiet, cv2.BORDER_CONSTANT, value=255)
        side_px = marker.shape[0]
        half_outer = tag_size_m / 2 * side_px / (cells * 40)
        centre = np.asarray(centre, dtype=float)
        # Image y points down: the tag's top-left corner is at -x, -y in camera coordinates.
        corners_3d = centre + np.array([[-half_outer, -half_outer, 0], [half_outer, -half_outer, 0], [half_outer, half_outer, 0], [-half_outer, half_outer, 0]])
        projected = (matrix @ corners_3d.T).T
        projected = (projected[:, :2] / projected[:, 2:3]).astype(np.float32)
        # Pixel edges of the marker image, in its pixel-centre coordinates.
        lo, hi = -0.5, side_px - 0.5
        source = np.array([[lo, lo], [hi, lo], [hi, hi], [lo, hi]], dtype=np.float32)
        homography = cv2.getPerspectiveTransform(source, projected)
        warped = cv2.warpPerspective(marker, homography, (width * scale, height * scale), flags=cv2.INTER_LINEAR, borderValue=0)
        mask = cv2.warpPerspective(np.full_like(marker, 255), homography, (width * scale, height * scale), flags=cv2.INTER_NEAREST)
        image[mask > 0] = warped[mask > 0]
    image = cv2.resize(image, (width, height), interpolation=cv2.INTER_AREA)
    return np.repeat(image[..., None], 3, axis=2)
