"""Scripted experts (privileged state) that drive the envs through the same action interface as a policy."""

from lerobot_umift.sim.experts.bulb import BulbExpert, BulbExpertConfig
from lerobot_umift.sim.experts.skewer import SkewerExpert, SkewerExpertConfig
from lerobot_umift.sim.experts.wipe import WipeExpert, WipeExpertConfig, run_episode

EXPERTS = {"WhiteboardWipe-v0": WipeExpert, "SkewerZucchini-v0": SkewerExpert, "BulbInsertion-v0": BulbExpert}

__all__ = ["EXPERTS", "BulbExpert", "BulbExpertConfig", "SkewerExpert", "SkewerExpertConfig", "WipeExpert", "WipeExpertConfig", "run_episode"]
