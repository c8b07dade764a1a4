"""The optional extras some tests need, and the switch that turns a missing one into a failure.

A test that needs a module of an extra calls ``need(module)``: where the module imports it is
returned; where it does not, the test is skipped, unless the environment is meant to have that
extra. ``ROLLER_RACER_REQUIRE_EXTRAS`` says which extras it is meant to have: a comma-separated
list of extra names (``make test`` sets it in every lane to the extras that lane installs), or
``1`` for every extra the package declares. A missing module of a required extra then fails
the test, naming the module and the extra, so that a broken install cannot pass as a skip.
"""

from __future__ import annotations

import importlib
import os
from importlib import metadata
from types import ModuleType

import pytest

# the module a test imports -> the extra of pyproject.toml that installs it (and the
# distribution that carries it; test_extras checks both against the package's metadata)
EXTRA_OF: dict[str, tuple[str, str]] = {
    "stable_baselines3": ("train", "stable-baselines3"),
    "casadi": ("optimal", "casadi"),
    "rl_zoo3": ("zoo", "rl_zoo3"),
    "optuna": ("tune", "optuna"),
    "psycopg": ("tune", "psycopg"),
    "sb3_contrib": ("benchmark", "sb3-contrib"),
    "rliable": ("benchmark", "rliable"),
    "sbx": ("sbx", "sbx-rl"),
    "ray": ("rllib", "ray"),
    "ray.rllib": ("rllib", "ray"),
}


def declared_extras() -> list[str]:
    """The extras the installed roller-racer declares."""
    return list(metadata.metadata("roller-racer").get_all("Provides-Extra") or [])


def required_extras() -> set[str]:
    """The extras this environment is meant to have, from ROLLER_RACER_REQUIRE_EXTRAS."""
    value = os.environ.get("ROLLER_RACER_REQUIRE_EXTRAS", "").strip()
    if not value or value == "0":
        return set()
    if value == "1":
        return set(declared_extras())
    return {e.strip() for e in value.split(",") if e.strip()}


def need(module: str) -> ModuleType:
    """Imports ``module``; skips the test without it, or fails where its extra is required."""
    extra, dist = EXTRA_OF[module]
    try:
        return importlib.import_module(module)
    except ImportError as e:
        msg = f"{module} ({dist}, the '{extra}' extra) does not import: {e}"
        if extra in required_extras():
            pytest.fail(f"{msg}; ROLLER_RACER_REQUIRE_EXTRAS requires that extra", pytrace=False)
        pytest.skip(msg, allow_module_level=True)
