"""The results page's generated part is rewritten between its markers; the hand-written text is kept."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from lerobot_umift.evaluation.results_doc import (
    GENERATED_BEGIN,
    GENERATED_END,
    TITLE,
    ResultsDocError,
    splice_generated,
)

REPO = Path(__file__).resolve().parents[2]

PAGE = f"""{TITLE}

A summary written by hand, with a table:

| Task | ACP |
|---|---|
| wiping | 40/70 |

{GENERATED_BEGIN}

Old tables: ACP 0/5.

{GENERATED_END}

## Run B
The discussion of run B.
"""


def _splice_from_the_command_line(generated: Path, page: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "lerobot_umift.evaluation.results_doc", str(generated), str(page)],
                          capture_output=True, text=True)


def test_a_rerun_replaces_only_the_generated_part():
    page = splice_generated(PAGE, "New tables: ACP 5/5.\n")
    assert "Old tables" not in page
    assert "New tables: ACP 5/5." in page
    head, rest = page.split(GENERATED_BEGIN)
    generated, tail = rest.split(GENERATED_END)
    assert head == PAGE.split(GENERATED_BEGIN)[0]
    assert tail == PAGE.split(GENERATED_END)[1]
    assert generated.strip() == "New tables: ACP 5/5."


def test_splicing_the_same_tables_twice_changes_nothing():
    once = splice_generated(PAGE, "New tables.")
    assert splice_generated(once, "New tables.") == once


def test_a_new_page_gets_the_title_and_both_markers():
    page = splice_generated(None, "Tables.")
    lines = page.splitlines()
    assert lines[0] == TITLE
    assert lines.index(GENERATED_BEGIN) < lines.index("Tables.") < lines.index(GENERATED_END)


def test_a_page_of_the_old_layout_keeps_its_discussion():
    # before the begin marker existed, everything above the discussion marker was generated
    old = f"{TITLE}\n\nProduced by the script.\n\n{GENERATED_END}\n\n## Run B\nKept.\n"
    page = splice_generated(old, "Tables.")
    assert "Produced by the script." not in page
    assert page.endswith(f"{GENERATED_END}\n\n## Run B\nKept.\n")


def test_a_page_without_markers_is_kept_whole_below_the_tables():
    notes = "# My notes\n\nACP 3/5 on my GPU run.\n"
    page = splice_generated(notes, "Tables.")
    assert page.index("Tables.") < page.index(GENERATED_END) < page.index("ACP 3/5 on my GPU run.")
    assert "# My notes" in page


def test_markers_out_of_order_name_the_fix():
    broken = f"{TITLE}\n{GENERATED_END}\ntext\n{GENERATED_BEGIN}\n"
    with pytest.raises(ResultsDocError, match="put the line"):
        splice_generated(broken, "Tables.")
    with pytest.raises(ResultsDocError, match="marker"):
        splice_generated(PAGE, f"Tables.\n{GENERATED_END}\n")


def test_a_page_that_lost_its_discussion_marker_is_refused_not_overwritten():
    page = PAGE.replace(GENERATED_END + "\n", "")
    with pytest.raises(ResultsDocError, match="add the line"):
        splice_generated(page, "Tables.")


def test_the_command_line_writes_the_page(tmp_path):
    generated = tmp_path / "generated.md"
    generated.write_text("Tables from the run.\n")
    page = tmp_path / "docs" / "results.md"
    page.parent.mkdir()
    page.write_text(PAGE)
    result = _splice_from_the_command_line(generated, page)
    assert result.returncode == 0, result.stderr
    text = page.read_text()
    assert "Tables from the run." in text and "Old tables" not in text
    assert "A summary written by hand" in text and "The discussion of run B." in text


def test_the_projects_results_page_keeps_its_summary_and_runs_on_a_rerun():
    page = (REPO / "docs" / "results.md").read_text()
    lines = page.splitlines()
    assert lines.index(GENERATED_BEGIN) < lines.index(GENERATED_END), "docs/results.md needs both markers, in order"
    summary = page.split(GENERATED_BEGIN)[0]
    rerun = splice_generated(page, "Tables.")
    assert rerun.startswith(summary)
    assert rerun.rstrip().endswith(page.split(GENERATED_END)[1].rstrip())  # trailing blank lines are not content


def test_the_command_line_refuses_a_broken_page_and_leaves_it_as_it_was(tmp_path):
    generated = tmp_path / "generated.md"
    generated.write_text("Tables from the run.\n")
    page = tmp_path / "results.md"
    broken = PAGE.replace(GENERATED_END + "\n", "")
    page.write_text(broken)
    result = _splice_from_the_command_line(generated, page)
    assert result.returncode == 2
    assert "left as it was" in result.stderr and GENERATED_END in result.stderr
    assert page.read_text() == broken
