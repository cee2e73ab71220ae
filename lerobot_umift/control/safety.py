"""Per-axis wrench thresholds in the sensor frames: nothing above a threshold passes silently (SPEC 4)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lerobot_umift.features import WRENCH_FIELDS

FINGERS = ("left", "right")


@dataclass(frozen=True)
class SafetyConfig:
    """Thresholds on |wrench component| in each sensor's own frame.

    Args:
        grasp_axis_limit_n: along the grasp axis (SPEC 4: 25 N; 50 N for the lightbulb task).
        other_force_limit_n: on the two other force axes (SPEC 4: 20 N).
        torque_limit_nm: on each moment axis; the paper sets none (inf), CoinFT is calibrated to about 0.5 N·m.
        grasp_axis_index: which force component is the grasp axis (2 = Fz, see control.fingers).
    """

    grasp_axis_limit_n: float = 25.0
    other_force_limit_n: float = 20.0
    torque_limit_nm: float = math.inf
    grasp_axis_index: int = 2

    def __post_init__(self) -> None:
        for name in ("grasp_axis_limit_n", "other_force_limit_n", "torque_limit_nm"):
            value = getattr(self, name)
            if math.isnan(value) or value <= 0:
                raise ValueError(f"SafetyConfig.{name} must be positive, got {value}")
        for name in ("grasp_axis_limit_n", "other_force_limit_n"):  # the paper's limits: never switched off
            if math.isinf(getattr(self, name)):
                raise ValueError(f"SafetyConfig.{name} must be finite (SPEC 4: 25 N grasp axis, 20 N other axes), got inf")
        if self.grasp_axis_index not in (0, 1, 2):
            raise ValueError(f"SafetyConfig.grasp_axis_index must be 0, 1 or 2, got {self.grasp_axis_index}")

    def limits(self) -> np.ndarray:
        """The 6 per-axis limits in sensor-frame order [fx, fy, fz, tx, ty, tz]."""
        out = np.array([self.other_force_limit_n] * 3 + [self.torque_limit_nm] * 3, dtype=float)
        out[self.grasp_axis_index] = self.grasp_axis_limit_n
        return out


@dataclass(frozen=True)
class SafetyEvent:
    """A threshold crossing (or an unreadable wrench) on one finger's sensor."""

    finger: str
    axis: str
    value: float
    limit: float
    time_s: float | None = None

    def describe(self) -> str:
        """One line for logs and errors."""
        if self.axis.startswith("stale"):
            return f"{self.finger} CoinFT {self.axis}: sensor stream lost, motion stopped"
        if not math.isfinite(self.value):
            reading = "NaN" if math.isnan(self.value) else f"{self.value:+}"
            return f"{self.finger} CoinFT {self.axis} is {reading}: sensor fault, motion stopped"
        unit = "N" if self.axis.startswith("f") else "N·m"
        return f"{self.finger} CoinFT {self.axis} = {self.value:+.2f} {unit} exceeds the {self.limit:g} {unit} safety limit: motion stopped"


class SafetyThresholdExceeded(RuntimeError):
    """Raised by callers that turn a :class:`SafetyEvent` into a stop."""

    def __init__(self, event: SafetyEvent) -> None:
        super().__init__(event.describe())
        self.event = event


class SafetyMonitor:
    """Checks both finger wrenches each tick; keeps the first event until :meth:`clear`."""

    def __init__(self, config: SafetyConfig | None = None) -> None:
        self.config = config or SafetyConfig()
        self._limits = self.config.limits()
        # For the fast path an infinite limit (no torque limit) becomes the largest float, so an
        # infinite or NaN reading fails the one comparison and takes the slow path, which names it.
        finite_limits = np.nan_to_num(self._limits, posinf=np.finfo(float).max)
        self._limits_both = np.concatenate([finite_limits, finite_limits])
        self.tripped: SafetyEvent | None = None

    def check(self, wrench_left: np.ndarray, wrench_right: np.ndarray, time_s: float | None = None) -> SafetyEvent | None:
        """Return the worst violation of this tick (largest ratio to its limit), or None.

        A NaN or infinite component counts as a violation (a sensor fault), whatever its limit.
        """
        for finger, wrench in (("left", wrench_left), ("right", wrench_right)):
            if np.shape(wrench) != (6,):
                raise ValueError(f"{finger} wrench must have 6 values, got shape {np.shape(wrench)}")
        both = np.concatenate((wrench_left, wrench_right))
        if (np.abs(both) <= self._limits_both).all():  # NaN and inf compare False: slow path
            return None
        worst: SafetyEvent | None = None
        worst_ratio = 1.0
        for finger, wrench in (("left", wrench_left), ("right", wrench_right)):
            values = np.asarray(wrench, dtype=float)
            magnitude = np.abs(values)
            if not np.all(np.isfinite(values)):
                axis = int(np.flatnonzero(~np.isfinite(values))[0])
                worst = SafetyEvent(finger, WRENCH_FIELDS[axis], float(values[axis]), float(self._limits[axis]), time_s)
                break
            ratios = magnitude / self._limits
            axis = int(np.argmax(ratios))
            if ratios[axis] > worst_ratio:
                worst_ratio = float(ratios[axis])
                worst = SafetyEvent(finger, WRENCH_FIELDS[axis], float(values[axis]), float(self._limits[axis]), time_s)
        if worst is not None and self.tripped is None:
            self.tripped = worst
        return worst

    def clear(self) -> None:
        """Re-arm after the operator has dealt with the event."""
        self.tripped = None
