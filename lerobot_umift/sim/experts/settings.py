"""``NAME=VALUE`` overrides of a scripted expert's config, as ``umift sim-record --expert-setting`` takes them.

Each value is parsed by the type of the field's default (bool, int, float, or a tuple of numbers
written ``low,high``; numbers must be finite; a field that defaults to ``None`` by its annotated
type, and ``none`` sets it back), then the config's own ``__post_init__`` checks the ranges. A name
the config lacks is refused with the list of the names it has.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import types
import typing
from typing import Any

_TRUE = {"true", "1", "yes", "on"}
_FALSE = {"false", "0", "no", "off"}


class ExpertSettingError(ValueError):
    """An ``--expert-setting`` that names no field or has a value of the wrong type."""


def _finite(value: float) -> float:
    if not math.isfinite(value):
        raise ValueError(value)
    return value


def parse_setting_value(name: str, text: str, example: Any, default: Any) -> Any:
    """``text`` as a value of the same type as ``example`` (the field's default, or a value of its annotated type
    when the default is ``None``); raises :class:`ExpertSettingError` naming ``name`` and quoting ``default``."""
    try:
        if isinstance(example, bool):
            lowered = text.strip().lower()
            if lowered not in _TRUE | _FALSE:
                raise ValueError(text)
            return lowered in _TRUE
        if isinstance(example, int):
            return int(text)
        if isinstance(example, float):
            return _finite(float(text))
        if isinstance(example, tuple):
            items = [item for item in text.split(",") if item.strip()]
            if len(items) != len(example):
                raise ValueError(text)
            return tuple(_finite(type(d)(item)) for d, item in zip(example, items, strict=True))
    except ValueError:
        shape = ",".join(type(d).__name__ for d in example) if isinstance(example, tuple) else type(example).__name__
        raise ExpertSettingError(f"--expert-setting {name}={text}: expected {shape} (the default is {default!r})") from None
    raise ExpertSettingError(f"--expert-setting {name}: this field ({type(example).__name__}) cannot be set from the command line")


def _example_of(annotation: Any) -> Any:
    """A value of the non-None type of an ``X | None`` annotation (``0.0`` for ``float | None``), to parse by."""
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        kinds = [kind for kind in typing.get_args(annotation) if kind is not type(None)]
        if len(kinds) == 1 and kinds[0] in (bool, int, float):
            return kinds[0]()
    return None


def parse_settings(pairs: list[str]) -> dict[str, str]:
    """``["a=1", "b=x"]`` as ``{"a": "1", "b": "x"}``; a pair without ``=`` or given twice is refused."""
    settings: dict[str, str] = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ExpertSettingError(f"--expert-setting {pair!r}: write NAME=VALUE, e.g. --expert-setting align_first=true")
        if name in settings:
            raise ExpertSettingError(f"--expert-setting {name} is given twice")
        settings[name] = value.strip()
    return settings


def expert_config_with(config_class: type, settings: dict[str, str], task: str = "") -> Any:
    """A ``config_class`` instance (a dataclass) with ``settings`` (field name -> text) in place of its defaults."""
    defaults = config_class()
    names = [f.name for f in dataclasses.fields(config_class)]
    unknown = sorted(set(settings) - set(names))
    if unknown:
        raise ExpertSettingError(
            f"the {task or config_class.__name__} expert has no setting {', '.join(unknown)}; its settings are: {', '.join(names)}"
        )
    hints = typing.get_type_hints(config_class)
    values = {}
    for name, text in settings.items():
        default = getattr(defaults, name)
        if default is None and text.lower() == "none":
            values[name] = None
        else:
            example = _example_of(hints.get(name)) if default is None else default
            values[name] = parse_setting_value(name, text, example, default)
    try:
        return dataclasses.replace(defaults, **values)
    except ValueError as error:
        raise ExpertSettingError(f"--expert-setting: {error}") from None


def make_expert(task: str, settings: dict[str, str] | None = None, seed: int | None = None):
    """The scripted expert of ``task`` with ``settings`` applied to its config (``expert.config_class``).

    Raises ``UnknownNameError`` listing the tasks with an expert, or :class:`ExpertSettingError`.
    """
    from lerobot_umift.sim.experts import EXPERTS
    from lerobot_umift.sim.tasks.base import UnknownNameError

    if task not in EXPERTS:
        raise UnknownNameError(f"no scripted expert for {task}; experts exist for: {', '.join(sorted(EXPERTS))}")
    expert_class = EXPERTS[task]
    return expert_class(expert_config_with(expert_class.config_class, settings or {}, task), seed=seed)


def add_expert_setting_argument(parser: argparse.ArgumentParser) -> None:
    """``--expert-setting NAME=VALUE`` (repeatable), as ``umift sim-expert`` and ``umift sim-record`` take it."""
    parser.add_argument(
        "--expert-setting",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a field of the task's expert config (repeatable), e.g. align_first=true for the bulb; "
        "a wrong name lists the fields",
    )
