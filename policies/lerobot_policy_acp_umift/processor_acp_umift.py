"""Pre/post-processors of ``acp_umift``: LeRobot's standard steps, with normalisation per feature.

What is normalised where, and why:
- ``observation.wrench_window``: mean/std per channel (processor ``normalizer_processor``).
- ``observation.state``: left in physical units; the model uses its poses only, made relative to the
  current TCP pose, which needs the absolute pose.
- images: identity here; the model scales depth (clip 0.5 m, [0, 1]) and applies the backbone's
  mean/std itself.
- ``action``: identity here (``unnormalizer_processor`` is a no-op). The model converts the chunk to
  the current TCP frame first and then min-max normalises positions, stiffness, width and grasp force
  (identity on rotation rows) with statistics of those relative quantities computed from the
  dataset, and undoes both at the chunk's own anchor pose, so ``select_action`` already returns the
  absolute 21-D action.
"""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline
from lerobot.processor.factory import make_default_policy_processor_steps, make_policy_processor_pipelines
from lerobot.processor.normalize_processor import NormalizerProcessorStep, UnnormalizerProcessorStep

from lerobot_umift import features as UF

from .configuration_acp_umift import AcpUmiftConfig, wrench_window_feature

NORMALIZED_INPUTS = (UF.WRENCH_WINDOW_KEY,)


def make_acp_umift_pre_post_processors(
    config: AcpUmiftConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """Rename -> batch -> device -> normalise (wrench window); unnormalise (identity) -> cpu."""
    steps = make_default_policy_processor_steps(config, dataset_stats)
    normalized = {k: wrench_window_feature(ft) for k, ft in config.input_features.items() if k in NORMALIZED_INPUTS}
    # Only the normalised features' statistics are saved. ``lerobot-train`` reloads this step from a
    # checkpoint with every input and output feature and the config's norm map, and, unless it resumes,
    # with every dataset statistic: the map's STATE: IDENTITY keeps observation.state in physical units
    # either way, and the wrench window, typed ENV, is standardised.
    normalized_stats = {k: v for k, v in (dataset_stats or {}).items() if k in NORMALIZED_INPUTS}
    normalize = NormalizerProcessorStep(features=normalized, norm_map=config.normalization_mapping, stats=normalized_stats)
    unnormalize = UnnormalizerProcessorStep(
        features={k: ft for k, ft in config.output_features.items() if k == "action"},
        norm_map=config.normalization_mapping,
        stats={},
    )
    return make_policy_processor_pipelines(
        input_steps=[steps.rename_observations, steps.add_batch_dim, steps.to_device, normalize],
        output_steps=[unnormalize, steps.to_cpu],
    )
