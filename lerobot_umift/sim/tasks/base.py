"""The task layer: a model fragment plus a short class (what is in the scene, how it starts, when it is done).

Robot, controller and task are separate layers (as in robosuite): a task never touches the
arm's servos or the compliance loop. It contributes an MJCF fragment for its scenario, places
and randomises its objects in :meth:`Task.reset` (only from the ``rng`` it is given), may watch
every physics step through hooks, and reports success/failure each env step. New tasks
subclass :class:`Task` and register with :func:`register_task`; importing the module from
``lerobot_umift/sim/tasks/__init__.py`` makes ``gym_umift/<name>`` and ``--env.task=<name>``
available, and a scripted expert goes into ``lerobot_umift.sim.experts.EXPERTS``.
"""

from __future__ import annotations

import abc
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from lerobot_umift.control.safety import SafetyConfig
from lerobot_umift.sim.scene import ModelFragment


class UnknownNameError(ValueError):
    """A task or scenario name that does not exist; the message lists the valid ones."""


@dataclass
class TaskStatus:
    """A task's verdict after one env step."""

    is_success: bool = False
    terminated: bool = False
    failure: str | None = None
    reward: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class StartState:
    """Where the robot begins an episode."""

    world_T_tcp: np.ndarray
    gripper_width_m: float


class Task(abc.ABC):
    """One manipulation task with named scenarios.

    Class attributes:
        name: gym task name (``WhiteboardWipe-v0``).
        scenarios: valid ``scenario=`` values; the first is the default.
        max_episode_steps: episode limit at the default 10 Hz policy rate.
        description: one sentence for ``task_description`` (language-conditioned policies).
    """

    name: ClassVar[str]
    scenarios: ClassVar[tuple[str, ...]]
    max_episode_steps: ClassVar[int]
    description: ClassVar[str]

    def __init__(self, scenario: str | None = None) -> None:
        scenario = scenario or self.scenarios[0]
        if scenario not in self.scenarios:
            raise UnknownNameError(f"unknown scenario {scenario!r} for {self.name}; valid scenarios: {', '.join(self.scenarios)}")
        self.scenario = scenario

    @property
    def safety(self) -> SafetyConfig:
        """The wrench thresholds for this task (SPEC 4: 25 N grasp axis, 20 N elsewhere)."""
        return SafetyConfig()

    @abc.abstractmethod
    def fragment(self) -> ModelFragment:
        """The scenario's MJCF (table, objects, textures); called once per env."""

    @abc.abstractmethod
    def bind(self, sim) -> None:
        """Resolve ids in the compiled :class:`Simulation` and install step hooks."""

    @abc.abstractmethod
    def reset(self, sim, rng: np.random.Generator) -> StartState:
        """Place and randomise the objects from ``rng`` only; return the robot's start state."""

    def after_settle(self, sim) -> None:
        """Called once the robot has settled at its start (e.g. to start counting)."""

    @abc.abstractmethod
    def evaluate(self, sim) -> TaskStatus:
        """Success/failure and the step's reward after an env step (called once per step)."""

    @abc.abstractmethod
    def privileged_state(self, sim) -> dict[str, Any]:
        """Ground truth for scripted experts and tests (never part of the observation)."""

    def before_render(self, renderer) -> None:
        """Upload changed textures to ``renderer`` (a :class:`CameraRenderer`)."""

    @classmethod
    def progress(cls, infos: Sequence[Mapping[str, Any]]) -> str:
        """How far an episode got, in one line, from the ``info`` of each of its env steps (``""`` if the
        task has nothing to say). ``umift rollout`` prints it after each episode's outcome: where a
        policy fails, this is how close it came."""
        return ""


def counted(count: int, noun: str) -> str:
    """A count with its noun for a :meth:`Task.progress` line: ``"1 wipe"``, ``"4 wipes"``."""
    return f"{count} {noun}" + ("" if count == 1 else "s")


TASKS: dict[str, type[Task]] = {}


def register_task(cls: type[Task]) -> type[Task]:
    """Class decorator adding a task to :data:`TASKS`."""
    TASKS[cls.name] = cls
    return cls


def task_class(name: str) -> type[Task]:
    """The task registered as ``name``; raises :class:`UnknownNameError` listing the valid ones."""
    from lerobot_umift.sim import tasks  # noqa: F401 - registers the built-in tasks

    if name not in TASKS:
        raise UnknownNameError(f"unknown task {name!r}; valid tasks: {', '.join(sorted(TASKS))}")
    return TASKS[name]
