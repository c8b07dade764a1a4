"""Marked sections of Markdown pages (roller_racer.sections): scripts replace their bodies and
nothing else."""

from __future__ import annotations

import pytest

from roller_racer.sections import fill, fill_page, sections

PAGE = """# A page

Prose people wrote.

<!-- results -->
| old | table |
<!-- /results -->

More prose, with a <!-- comment --> inside.
"""


def test_fill_replaces_only_the_sections_body():
    new = fill(PAGE, "results", "| new | table |\n|---|---|\n")
    assert new == PAGE.replace("| old | table |", "| new | table |\n|---|---|")
    # filling again with the same body changes nothing
    assert fill(new, "results", "| new | table |\n|---|---|") == new


def test_a_missing_section_is_an_error_naming_it_unless_appended():
    with pytest.raises(ValueError, match="'speeds'"):
        fill(PAGE, "speeds", "x")
    appended = fill(PAGE, "speeds", "| s |", append=True)
    assert appended == PAGE.rstrip("\n") + "\n\n<!-- speeds -->\n| s |\n<!-- /speeds -->\n"


def test_sections_lists_the_marks_in_order():
    assert sections(fill(PAGE, "speeds", "x", append=True)) == ["results", "speeds"]


def test_fill_page_writes_nothing_unless_every_section_is_there(tmp_path):
    page = tmp_path / "page.md"
    page.write_text(PAGE)
    with pytest.raises(ValueError, match="'missing'"):
        fill_page(page, {"results": "| a |", "missing": "| b |"})
    assert page.read_text() == PAGE
    fill_page(page, {"results": "| a |"})
    assert page.read_text() == PAGE.replace("| old | table |", "| a |")
