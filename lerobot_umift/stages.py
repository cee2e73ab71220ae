"""Resumable pipeline stages (``umift demo``, ``examples/reproduce_sim.sh``).

A stage's output counts as made only once the stage has finished and written a marker beside it,
``<output>.done``, holding the settings that made it (one line). A rerun then

- skips an output finished with the same settings;
- refuses one finished with other settings, naming both: a work folder is never silently mixed;
- clears what an interrupted stage left (a recording stopped at 10 of 40 episodes already has its
  ``meta/info.json``) and makes it again; a training that saved checkpoints under the same settings
  (``<output>.started``) is kept for ``lerobot-train --resume=true`` instead.

From a shell: ``python -m lerobot_umift.stages check|start|done OUTPUT SETTINGS`` (see :func:`main`).
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

DONE_SUFFIX = ".done"
STARTED_SUFFIX = ".started"

CHECK_FINISHED, CHECK_TO_MAKE, CHECK_MISMATCH, CHECK_TO_RESUME = 0, 1, 2, 3
"""Exit codes of ``check``: skip it, make it (anything unfinished is cleared), refused, resume it."""


class StageSettingsError(ValueError):
    """An output was finished with other settings than this run's."""


def _beside(output: Path, suffix: str) -> Path:
    return output.with_name(output.name + suffix)


def _clear(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()


def check_stage(output: str | Path, settings: str, resumable: bool = False) -> int:
    """What a run with ``settings`` must do about ``output``: one of the ``CHECK_*`` codes.

    Raises :class:`StageSettingsError` when ``output`` was finished with other settings. With
    ``resumable``, an unfinished output started with the same settings is kept (:data:`CHECK_TO_RESUME`);
    otherwise anything unfinished is removed first, with a note on stderr.
    """
    output = Path(output)
    settings = _one_line(settings)
    done = _beside(output, DONE_SUFFIX)
    if done.is_file():
        made_with = done.read_text().strip()
        if made_with == settings:
            return CHECK_FINISHED
        raise StageSettingsError(
            f"{output} was made with other settings than this run's:\n  made with: {made_with}\n  this run:  {settings}\n"
            f"rerun with the settings it was made with to go on with it, point the work folder at a new one, or delete "
            f"{output} and {done} to make it again"
        )
    started = _beside(output, STARTED_SUFFIX)
    if resumable and output.exists() and started.is_file() and started.read_text().strip() == settings:
        return CHECK_TO_RESUME
    if output.exists() or output.is_symlink():
        print(f"note: {output} was left unfinished by an earlier run (no {done.name}); making it again", file=sys.stderr)
        _clear(output)
    _clear(started)
    return CHECK_TO_MAKE


def start_stage(output: str | Path, settings: str) -> None:
    """Record the settings an unfinished output is being made with (what a resume must match)."""
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    _beside(output, STARTED_SUFFIX).write_text(_one_line(settings) + "\n")


def finish_stage(output: str | Path, settings: str) -> None:
    """Mark ``output`` finished with ``settings``; call it only after the stage succeeded."""
    output = Path(output)
    if not output.exists():
        raise FileNotFoundError(f"cannot mark {output} finished: the stage wrote nothing there")
    _beside(output, DONE_SUFFIX).write_text(_one_line(settings) + "\n")
    _clear(_beside(output, STARTED_SUFFIX))


def _one_line(settings: str) -> str:
    return " ".join(settings.split())


def main(argv: list[str] | None = None) -> int:
    """``check [--resumable] OUTPUT SETTINGS`` (exit code = ``CHECK_*``), ``start OUTPUT SETTINGS``, ``done OUTPUT SETTINGS``."""
    args = list(sys.argv[1:] if argv is None else argv)
    resumable = "--resumable" in args
    args = [a for a in args if a != "--resumable"]
    if len(args) != 3 or args[0] not in ("check", "start", "done"):
        print("usage: python -m lerobot_umift.stages check [--resumable]|start|done OUTPUT SETTINGS", file=sys.stderr)
        return CHECK_MISMATCH
    command, output, settings = args
    try:
        if command == "check":
            return check_stage(output, settings, resumable)
        (start_stage if command == "start" else finish_stage)(output, settings)
    except (StageSettingsError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        return CHECK_MISMATCH
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
