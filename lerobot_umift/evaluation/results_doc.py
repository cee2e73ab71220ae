"""Write the generated tables into ``docs/results.md`` and keep the hand-written text around them.

``examples/reproduce_sim.sh`` regenerates one part of the results page: its run header, the
``umift report`` tables and the stage times. That part lies between two marker lines. Everything
before :data:`GENERATED_BEGIN` (the title and the summary) and everything from
:data:`GENERATED_END` on (the discussion of each run) is written by hand and kept as it is.

    python -m lerobot_umift.evaluation.results_doc GENERATED.md docs/results.md
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

TITLE = "# Simulated reproduction of the UMI-FT policy comparison"
GENERATED_BEGIN = "<!-- generated: examples/reproduce_sim.sh rewrites from this line to the discussion marker -->"
GENERATED_END = "<!-- discussion: kept when examples/reproduce_sim.sh rewrites the tables above -->"


class ResultsDocError(ValueError):
    """The page's markers are missing or out of order; the message says how to mend it."""


def splice_generated(existing: str | None, generated: str) -> str:
    """The page with ``generated`` between the markers and the hand-written text kept.

    ``existing`` is the page's current text (None when there is no page yet). A page without the
    begin marker keeps nothing before the generated part but the title; a page without either
    marker is kept whole under the end marker, and a page with the begin marker alone is refused,
    so a rerun never loses text written by hand.
    """
    generated = generated.strip("\n")
    if GENERATED_BEGIN in generated or GENERATED_END in generated:
        raise ResultsDocError("the generated text holds a marker line itself; pass only the tables and stage times")
    lines = (existing or "").splitlines()
    begin = lines.index(GENERATED_BEGIN) if GENERATED_BEGIN in lines else None
    end = lines.index(GENERATED_END) if GENERATED_END in lines else None
    if begin is not None and end is None:
        raise ResultsDocError(
            f"the page has the generated-part marker (line {begin + 1}) but no discussion marker, so what follows it "
            f"cannot be told from the tables: add the line {GENERATED_END!r} where the hand-written discussion starts"
        )
    if begin is not None and end < begin:  # begin without end was refused above
        raise ResultsDocError(
            f"the discussion marker comes before the generated-part marker (lines {end + 1} and {begin + 1}): "
            f"put the line {GENERATED_BEGIN!r} above {GENERATED_END!r}"
        )
    head = "\n".join(lines[:begin]).rstrip("\n") if begin is not None else TITLE
    if end is not None:
        tail = "\n".join(lines[end:])
    elif existing and existing.strip():
        tail = GENERATED_END + "\n\n" + existing.strip("\n")
    else:
        tail = GENERATED_END
    return f"{head}\n\n{GENERATED_BEGIN}\n\n{generated}\n\n{tail.rstrip()}\n"


def main(argv: list[str] | None = None) -> int:
    """Splice a generated markdown file into the results page (created when missing)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("generated", type=Path, help="markdown of the run header, tables and stage times")
    parser.add_argument("page", type=Path, help="the results page to update, e.g. docs/results.md")
    args = parser.parse_args(argv)
    existing = args.page.read_text() if args.page.exists() else None
    try:
        text = splice_generated(existing, args.generated.read_text())
    except ResultsDocError as error:
        print(f"{args.page} left as it was: {error}", file=sys.stderr)
        return 2
    args.page.parent.mkdir(parents=True, exist_ok=True)
    args.page.write_text(text)
    print(f"wrote {args.page}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
