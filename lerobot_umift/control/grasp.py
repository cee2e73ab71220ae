"""Grasp-force loop at 30 Hz: a velocity command that blends width and force errors (SPEC 4).

``v = Kp (w* - w) - Kf (f* - f)`` in mm and mm/s, with ``v`` the opening speed of the fingers
(positive opens). SPEC 4 writes ``v_G = Kp (x_G* - x_G) + Kf (f_G* - f_G)`` for a closing
coordinate; in width terms the force term closes the gripper while the measured squeeze is below
its target, which is the sign here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from lerobot_umift.control.errors import ControlInputError


@dataclass(frozen=True)
class GraspForceConfig:
    """Gains and limits of the grasp-force loop; defaults are the public UMI-FT values (SPEC 4).

    Args:
        width_gain_per_s: Kp, mm/s of opening speed per mm of width error.
        force_gain_mm_per_s_per_n: Kf, mm/s of closing speed per N of missing grasp force.
        rate_hz: loop rate.
        min_width_mm, max_width_mm: stroke (WSG50: 0..110 mm).
        max_speed_mm_s: speed limit of the fingers (WSG50 allows up to 420 mm/s).
        max_grasp_force_n: the target is clipped to this (WSG50 force limit about 80 N).
    """

    width_gain_per_s: float = 5.0
    force_gain_mm_per_s_per_n: float = 3.0
    rate_hz: float = 30.0
    min_width_mm: float = 0.0
    max_width_mm: float = 110.0
    max_speed_mm_s: float = 400.0
    max_grasp_force_n: float = 80.0

    def __post_init__(self) -> None:
        for name in ("width_gain_per_s", "force_gain_mm_per_s_per_n", "min_width_mm"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"GraspForceConfig.{name} must be finite and >= 0, got {value}")
        for name in ("rate_hz", "max_speed_mm_s", "max_grasp_force_n", "max_width_mm"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"GraspForceConfig.{name} must be a positive finite number, got {value}")
        if self.min_width_mm >= self.max_width_mm:
            raise ValueError(f"GraspForceConfig.min_width_mm ({self.min_width_mm}) must be below max_width_mm ({self.max_width_mm})")


class GraspForceController:
    """Stateless apart from its config and a count of refused inputs; one call per 30 Hz tick."""

    def __init__(self, config: GraspForceConfig | None = None) -> None:
        self.config = config or GraspForceConfig()
        self.rejected_inputs = 0

    def velocity_mm_s(self, target_width_mm: float, width_mm: float, target_force_n: float, grasp_force_n: float) -> float:
        """Opening speed (mm/s, positive opens) for the next tick, limited in speed and by the stroke."""
        values = (target_width_mm, width_mm, target_force_n, grasp_force_n)
        if not all(math.isfinite(v) for v in values):
            self.rejected_inputs += 1
            raise ControlInputError(f"grasp controller inputs must be finite, got width*={target_width_mm}, width={width_mm}, "
                                    f"force*={target_force_n}, force={grasp_force_n}: holding the fingers (velocity 0)")
        config = self.config
        target_width = min(max(target_width_mm, config.min_width_mm), config.max_width_mm)
        target_force = min(max(target_force_n, 0.0), config.max_grasp_force_n)
        velocity = config.width_gain_per_s * (target_width - width_mm) - config.force_gain_mm_per_s_per_n * (target_force - grasp_force_n)
        velocity = max(-config.max_speed_mm_s, min(config.max_speed_mm_s, velocity))
        if (width_mm <= config.min_width_mm and velocity < 0) or (width_mm >= config.max_width_mm and velocity > 0):
            return 0.0
        return velocity
