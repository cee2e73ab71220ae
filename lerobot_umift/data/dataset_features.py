"""The features of a handheld UMI-FT dataset, built exactly as ``lerobot-record`` builds them.

The converter must write datasets that are interchangeable with live recordings, so instead of
restating the feature dictionary it asks the ``umi_ft_handheld`` robot for its observation and
action features and runs them through LeRobot's own default processors, as ``lerobot-record`` does.
"""

from __future__ import annotations


def handheld_robot(fps: int, image_height: int, image_width: int):
    """A (never connected) ``umi_ft_handheld`` robot with this frame shape: its features are the contract."""
    from lerobot_robot_umift import UmiFtHandheld, UmiFtHandheldConfig

    # The session is never opened: only the feature properties are read.
    config = UmiFtHandheldConfig(source="replay", session="<features only>", fps=fps, image_height=image_height, image_width=image_width)
    return UmiFtHandheld(config)


def handheld_dataset_features(fps: int, image_height: int = 240, image_width: int = 320, use_videos: bool = True) -> dict:
    """The dataset features ``lerobot-record --robot.type=umi_ft_handheld`` would create."""
    from lerobot.datasets import aggregate_pipeline_dataset_features, create_initial_features
    from lerobot.processor import make_default_processors
    from lerobot.utils.feature_utils import combine_feature_dicts

    robot = handheld_robot(fps, image_height, image_width)
    teleop_action_processor, _, robot_observation_processor = make_default_processors()
    return combine_feature_dicts(
        aggregate_pipeline_dataset_features(
            pipeline=teleop_action_processor,
            initial_features=create_initial_features(action=robot.action_features),
            use_videos=use_videos,
        ),
        aggregate_pipeline_dataset_features(
            pipeline=robot_observation_processor,
            initial_features=create_initial_features(observation=robot.observation_features),
            use_videos=use_videos,
        ),
    )
