"""Config refusals that reach the user of a LeRobot command line.

LeRobot 0.6.1 holds the policy, robot and teleoperator configs in ``Optional`` fields
(``TrainPipelineConfig.policy: PreTrainedConfig | None``, ``RecordConfig.teleop``, ...). draccus
decodes such a field by trying each member of the union and, when all fail, reports only
"Couldn't instantiate class X using the given arguments": the ``__post_init__`` message that names
the flag and its fix is dropped. :func:`logs_refusals` logs that message before it propagates.
"""

from __future__ import annotations

import functools
import logging


def logs_refusals(cls: type) -> type:
    """Class decorator: a ``ValueError`` or ``TypeError`` raised by ``cls.__post_init__`` is logged
    (as an error, on the class's module logger) before it propagates."""
    validate = cls.__post_init__
    logger = logging.getLogger(cls.__module__)

    @functools.wraps(validate)
    def __post_init__(self, *args, **kwargs) -> None:
        try:
            validate(self, *args, **kwargs)
        except (ValueError, TypeError) as refusal:
            logger.error("%s refused: %s", type(self).__name__, refusal)
            raise

    cls.__post_init__ = __post_init__
    return cls
