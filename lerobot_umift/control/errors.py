"""Errors the controllers raise on inputs they refuse."""

from __future__ import annotations


class ControlInputError(ValueError):
    """An input a controller refused; the loop keeps the previous command (or holds the fingers)."""
