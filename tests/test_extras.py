"""The switch that makes a missing extra a failure (tests/extras.py), and its table of which
extra installs which module, against the package's own metadata."""

from __future__ import annotations

import re
from importlib import metadata

import pytest

import extras


def test_each_module_is_installed_by_the_extra_the_table_names():
    requires = metadata.requires("roller-racer") or []
    by_extra: dict[str, set[str]] = {}
    for line in requires:
        m = re.search(r"""extra\s*==\s*["']([^"']+)["']""", line)
        if m:
            name = re.match(r"[A-Za-z0-9_.\-]+", line).group(0)  # type: ignore[union-attr]
            by_extra.setdefault(m.group(1), set()).add(name.lower().replace("_", "-"))
    assert set(by_extra) == set(extras.declared_extras())
    for module, (extra, dist) in extras.EXTRA_OF.items():
        assert dist.lower().replace("_", "-") in by_extra[extra], (module, extra, by_extra[extra])


@pytest.mark.parametrize(
    ("value", "outcome"),
    [
        ("", pytest.skip.Exception),
        ("0", pytest.skip.Exception),
        ("zoo,tune", pytest.skip.Exception),
        ("train", pytest.fail.Exception),
        ("zoo, train", pytest.fail.Exception),
        ("1", pytest.fail.Exception),
    ],
)
def test_a_missing_module_skips_unless_its_extra_is_required(monkeypatch, value, outcome):
    monkeypatch.setitem(extras.EXTRA_OF, "roller_racer_no_such_module", ("train", "nothing"))
    monkeypatch.setenv("ROLLER_RACER_REQUIRE_EXTRAS", value)
    with pytest.raises(outcome, match="roller_racer_no_such_module .*'train' extra"):
        extras.need("roller_racer_no_such_module")


def test_a_module_that_imports_is_returned_whatever_the_switch(monkeypatch):
    monkeypatch.setitem(extras.EXTRA_OF, "json", ("train", "nothing"))
    monkeypatch.setenv("ROLLER_RACER_REQUIRE_EXTRAS", "1")
    assert extras.need("json").dumps([1]) == "[1]"
