"""A rollout step by step, as one CSV row per policy step: what the policy asked for, what the fingers felt.

``umift rollout --steps-out DIR`` writes one ``steps_seed<SEED>.csv`` per episode. Where a policy
fails, these rows say how: the stiffness it commanded when contact began, the spring offset
(virtual target minus reference) it pressed with, the grasp force it asked for against what each
CoinFT measured, and every scalar the task reports in ``info`` (``pin_depth_m``, ``remaining_ink_cm2``,
...). Columns with the ``info_`` prefix are the task's; the rest are the same for every task.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping, Sequence
from numbers import Real
from pathlib import Path
from typing import Any

import numpy as np

from lerobot_umift.control.fingers import FingerGeometry
from lerobot_umift.features import ACP_ACTION_SLICES

_AXES = ("fx", "fy", "fz")


def fused_forces(state: np.ndarray, geometry: FingerGeometry) -> tuple[float, float]:
    """(contact force |f| at the TCP, grasp force) in N from ``observation.state``'s two finger wrenches.

    The squeeze cancels in the fused TCP wrench, so the first is the external contact alone.
    """
    left, right = state[10:16], state[16:22]
    contact = float(np.linalg.norm(geometry.wrench_tcp(left, right, state[9])[:3]))
    return contact, float(geometry.grasp_force_n(left, right))


def step_row(
    step: int, time_s: float, state: np.ndarray, action: np.ndarray, info: Mapping[str, Any], geometry: FingerGeometry
) -> dict[str, float]:
    """One policy step: measured TCP position, width and finger forces; the commanded stiffness, spring
    offset, width and grasp force; the fused contact and grasp forces; the task's scalar ``info``.

    ``state`` is ``observation.state`` after the step (22 values), ``action`` the 21-D ACP action
    that was executed.
    """
    state, action = np.asarray(state, dtype=float), np.asarray(action, dtype=float)
    left, right = state[10:16], state[16:22]
    reference, virtual = action[ACP_ACTION_SLICES["reference_pose9"]], action[ACP_ACTION_SLICES["virtual_pose9"]]
    row: dict[str, float] = {"step": step, "time_s": time_s}
    row |= {f"tcp_{axis}_m": float(state[i]) for i, axis in enumerate("xyz")}
    row["gripper_width_m"] = float(state[9])
    row["cmd_stiffness_n_per_m"] = float(action[ACP_ACTION_SLICES["stiffness"]][0])
    row["cmd_spring_offset_m"] = float(np.linalg.norm(virtual[:3] - reference[:3]))
    row["cmd_gripper_width_m"] = float(action[ACP_ACTION_SLICES["gripper_width_m"]][0])
    row["cmd_grasp_force_n"] = float(action[ACP_ACTION_SLICES["grasp_force_n"]][0])
    row["contact_force_n"], row["grasp_force_n"] = fused_forces(state, geometry)
    for finger, wrench in (("left", left), ("right", right)):
        row |= {f"{finger}_{axis}_n": float(wrench[i]) for i, axis in enumerate(_AXES)}
    for key, value in sorted(info.items()):
        if isinstance(value, (bool, np.bool_)):
            row[f"info_{key}"] = float(bool(value))
        elif isinstance(value, Real) or (isinstance(value, np.ndarray) and value.ndim == 0):
            row[f"info_{key}"] = float(value)
    return row


def write_step_log(rows: Sequence[Mapping[str, float]], path: str | Path) -> Path:
    """Write the rows as CSV (the union of their columns, first-seen order; a missing value is left empty)."""
    if not rows:
        raise ValueError("no steps to write: the episode must have run at least one step")
    columns = list(dict.fromkeys(key for row in rows for key in row))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns, restval="")
        writer.writeheader()
        writer.writerows(rows)
    return path
