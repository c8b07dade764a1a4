"""Marked sections of Markdown pages. People write the pages; scripts write tables and figures
into them, each between ``<!-- name -->`` and ``<!-- /name -->``, and nothing else.

    text = fill(text, "benchmark-table", table)     # replaces the section's body
    fill_page(Path("docs/optimal.md"), {"optimal-front": table, ...})
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path

from roller_racer.files import write_text


def _pattern(name: str) -> re.Pattern[str]:
    return re.compile(rf"<!-- {re.escape(name)} -->\n.*?<!-- /{re.escape(name)} -->", re.S)


def fill(text: str, name: str, body: str, *, append: bool = False) -> str:
    """``text`` with the body of its section ``name`` replaced by ``body``. A page without
    the section is a ValueError naming it, unless ``append``: then the section is added at
    the end (for a page that a script starts)."""
    section = f"<!-- {name} -->\n{body.strip(chr(10))}\n<!-- /{name} -->"
    pattern = _pattern(name)
    if pattern.search(text) is None:
        if not append:
            raise ValueError(
                f"the page has no section {name!r} (<!-- {name} --> ... <!-- /{name} -->): "
                "write it where the table belongs"
            )
        return text.rstrip("\n") + "\n\n" + section + "\n"
    return pattern.sub(lambda _: section, text, count=1)


def sections(text: str) -> list[str]:
    """The names of the page's marked sections, in order."""
    return re.findall(r"<!-- (?!/)([\w.+-]+) -->\n", text)


def fill_page(path: Path, bodies: Mapping[str, str], *, append: bool = False) -> None:
    """Fills the sections ``bodies`` names in the page ``path`` (see ``fill``); the page is
    written only if every section is there (or ``append``)."""
    text = path.read_text() if path.is_file() else ""
    for name, body in bodies.items():
        text = fill(text, name, body, append=append)
    write_text(path, text)
