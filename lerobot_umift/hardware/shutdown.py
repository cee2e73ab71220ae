"""Run every step of a stop or a shutdown even when one of them raises.

A stop that gives up at its first failure leaves the later parts running: a gripper still closing
after the arm's servoStop raised, a socket and a thread left open after a failed hold. Every step
is attempted; the first error is raised once all have run, and the later ones are logged.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable

logger = logging.getLogger(__name__)


def run_every_step(steps: Iterable[tuple[str, Callable[[], object]]]) -> None:
    """Call each ``(name, step)`` in order whatever the others raise; re-raise the first error."""
    first: BaseException | None = None
    for name, step in steps:
        try:
            step()
        except BaseException as error:  # noqa: BLE001 - re-raised below, after the remaining steps
            if first is None:
                first = error
            else:
                logger.error("%s failed too (after an earlier step had failed): %s", name, error)
            logger.debug("%s failed", name, exc_info=error)
    if first is not None:
        raise first
