"""Scripted experts (privileged state) that drive the envs through the same action interface as a policy."""

from lerobot_umift.sim.experts.bulb import BulbExpert, BulbExpertConfig
from lerobot_umift.sim.experts.skewer import SkewerExpert, SkewerExpertConfig
from lerobot_umift.sim.experts.wipe import WipeExpert, WipeExpertConfig, run_episode

EXPERTS = {"WhiteboardWipe-v0": WipeExpert, "SkewerZucchini-v0": SkewerExpert, "BulbInsertion-v0": BulbExpert}
EXPERT_CONFIGS = {"WhiteboardWipe-v0": WipeExpertConfig, "SkewerZucchini-v0": SkewerExpertConfig, "BulbInsertion-v0": BulbExpertConfig}

__all__ = ["EXPERTS", "EXPERT_CONFIGS", "BulbExpert", "BulbExpertConfig", "SkewerExpert", "SkewerExpertConfig", "WipeExpert", "WipeExpertConfig", "run_episode"]
