"""How an episode of :class:`~lerobot_umift.sim.env.UmiftEnv` ended, named from its last ``info``.

The env owns the info keys (``is_success``, ``failure``, ``safety_event``); the step limit is not
the env's to know (gymnasium's ``TimeLimit`` or the caller's loop ends the episode), so the caller
says whether the env itself ended it. ``umift rollout`` and ``umift sim-discrimination`` both name
their episodes with :func:`episode_outcome`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

SUCCESS = "success"
SAFETY_STOP = "safety_stop"  # the env's ``failure`` for a CoinFT or controller limit
STEP_LIMIT = "step_limit"
ENDED_WITHOUT_SUCCESS = "failed"  # the task ended the episode without naming a failure


def episode_outcome(info: Mapping[str, Any], ended: bool) -> str:
    """``"success"``; ``"safety_stop"`` (``info["safety_event"]`` says which limit); the task's failure
    name (``"too_many_wipes"``, ``"eraser_fell_off_table"``, ``"physics_unstable"``, ...); or
    ``"step_limit"`` when the episode ran out of steps (``ended`` False: the env did not end it).
    """
    if info.get("is_success", False):
        return SUCCESS
    if info.get("safety_event"):
        return SAFETY_STOP
    failure = str(info.get("failure") or "")
    if failure:
        return failure
    return ENDED_WITHOUT_SUCCESS if ended else STEP_LIMIT
