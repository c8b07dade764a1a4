"""The env library stands apart from the lab (issue #32, item 4).

The library is the package ``roller_racer`` itself: the envs, the SB3 adapter, the
parameters, the gaits, the analysis and the bound, the renderer, the policies and the tasks.
The lab is its subpackage ``roller_racer.lab``: training, comparison, the benchmarks, the
robustness study, the adaptive stroke and the teacher, tuning, RLlib, the zoo hook and the
command line. No library module may import a lab module, not even inside a function, and
importing the library must load none. No module of the package, library or lab, takes part
in an import circle. The lab's old names (``roller_racer.train``) still import, as the same
modules.
"""

from __future__ import annotations

import ast
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

import roller_racer

from extras import need

PACKAGE = Path(roller_racer.__file__).parent
LAB = PACKAGE / "lab"
LIBRARY = {
    "__init__",
    "analysis",
    "dynamics",
    "env",
    "files",
    "gaits",
    "goal_env",
    "goal_policies",
    "her",
    "jax_policies",
    "optimal",
    "params",
    "policies",
    "render",
    "sb3",
    "sections",
    "steering",
    "tasks",
}
#: library modules that import only with an extra beyond train's: module -> the module it needs
#: (the import tests take them where that imports; tests/test_jax_policies.py needs it itself)
NEEDS = {"jax_policies": "sbx"}


def importable_library() -> list[str]:
    """The library's modules that import here (those of NEEDS where their module is found)."""
    return sorted(
        m
        for m in LIBRARY - {"__init__"}
        if m not in NEEDS or importlib.util.find_spec(NEEDS[m]) is not None
    )


#: lab modules that were born in the lab (after the split), so they have no old name
BORN_IN_LAB = {"resume", "rllib_env", "task_score"}


def _modules() -> dict[str, Path]:
    """Every module of the package by its name below ``roller_racer``: ``train`` for the
    library's, ``lab.train`` for the lab's (``lab`` for the lab's ``__init__``)."""
    found = {p.stem: p for p in PACKAGE.glob("*.py")}
    found |= {f"lab.{p.stem}": p for p in LAB.glob("*.py")}
    found["lab"] = found.pop("lab.__init__")
    return found


MODULES = _modules()


def _imports(source: str) -> set[str]:
    """The package modules that ``source`` imports anywhere (function bodies included), by
    their names in ``MODULES``; a name imported from a package (``from roller_racer import
    RollerRacerEnv``, ``from roller_racer.lab import train``) is an import of that package's
    module if it is one, else of the package's ``__init__``."""
    names: set[str] = set()

    def add(dotted: str, imported: list[str]) -> None:
        parts = dotted.split(".")
        if parts[0] != "roller_racer":
            return
        below = ".".join(parts[1:])
        package = below or "__init__"
        for a in imported or [""]:
            child = f"{below}.{a}".lstrip(".")
            # the native module _core is a module of its own, not a name of __init__
            names.add(child if a and (child in MODULES or child == "_core") else package)

    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            add(node.module, [a.name for a in node.names])
        elif isinstance(node, ast.Import):
            for a in node.names:
                add(a.name, [])
    return names & set(MODULES)


def test_the_import_walk_sees_what_it_should():
    """The walker itself, on source written here: each spelling of an import resolves to
    the module it names."""
    sample = (
        "from roller_racer import RollerRacerEnv, analysis\n"
        "from roller_racer.lab import agents\n"
        "import roller_racer.lab.train\n"
        "import numpy\n"
        "from roller_racer import _core\n"
        "def f():\n"
        "    from roller_racer.lab.grid import iqm\n"
        "    from roller_racer.lab import *\n"
    )
    assert _imports(sample) == {
        "__init__",
        "analysis",
        "lab",
        "lab.agents",
        "lab.grid",
        "lab.train",
    }


def test_every_module_of_the_package_is_either_library_or_lab():
    top = {p.stem for p in PACKAGE.glob("*.py")}
    assert top == LIBRARY, f"a module outside the lab that is not in LIBRARY: {top ^ LIBRARY}"
    lab = {m for m in MODULES if m.startswith("lab")}
    # the lab as the issue lists it, and the modules added since: if a module is added, say
    # which side it is on
    assert not BORN_IN_LAB & roller_racer.MOVED_TO_LAB
    assert lab == {"lab"} | {f"lab.{m}" for m in roller_racer.MOVED_TO_LAB | BORN_IN_LAB}


def test_no_library_module_imports_the_lab_even_inside_a_function():
    for name in sorted(LIBRARY):
        lab = _imports(MODULES[name].read_text()) - LIBRARY
        assert not lab, f"roller_racer.{name} imports lab module(s) {sorted(lab)}"


def test_importing_the_library_loads_no_lab_module():
    need("stable_baselines3")  # roller_racer.sb3
    need("casadi")  # roller_racer.optimal's solver, loaded when it solves
    code = (
        "import sys\n"
        + "".join(f"import roller_racer.{m}\n" for m in importable_library())
        + "print(' '.join(sorted(m for m in sys.modules if m.startswith('roller_racer.'))))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split()
    loaded = {m.split(".")[1] for m in out}
    assert loaded - {"_core"} <= LIBRARY, sorted(loaded - LIBRARY - {"_core"})
    assert loaded >= set(importable_library())


def test_the_library_works_with_the_lab_taken_away(tmp_path):
    """The package copied without ``lab/``: every library module imports, an env of each
    registered task steps, and the lab (under either name) is not there."""
    need("stable_baselines3")
    need("casadi")
    shutil.copytree(
        PACKAGE, tmp_path / "roller_racer", ignore=shutil.ignore_patterns("lab", "__pycache__")
    )
    code = (
        "import gymnasium as gym\n"
        + "".join(f"import roller_racer.{m}\n" for m in importable_library())
        + "import roller_racer\n"
        "assert roller_racer.__file__.startswith(%r), roller_racer.__file__\n"
        "for task in roller_racer.ENV_IDS:\n"
        "    env = gym.make(task)\n"
        "    env.reset(seed=0)\n"
        "    for _ in range(3):\n"
        "        env.step(env.action_space.sample())\n"
        "for name in ('roller_racer.lab', 'roller_racer.train'):\n"
        "    try:\n"
        "        __import__(name)\n"
        "    except ModuleNotFoundError:\n"
        "        pass\n"
        "    else:\n"
        "        raise SystemExit(name + ' imported')\n"
        "print(len(roller_racer.ENV_IDS))\n"
    ) % str(tmp_path)
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(tmp_path)},
    )
    assert out.returncode == 0, out.stderr
    assert int(out.stdout) == len(roller_racer.ENV_IDS) >= 3


def test_the_package_has_no_import_circle():
    """Not even through a function-local import: every module of the package, library and
    lab, sits above the modules it imports."""
    graph = {m: _imports(p.read_text()) - {m} for m, p in MODULES.items()}
    seen: dict[str, int] = {}

    def visit(m: str, path: list[str]) -> None:
        if seen.get(m) == 1:
            raise AssertionError("import circle: " + " -> ".join([*path, m]))
        if seen.get(m) == 2:
            return
        seen[m] = 1
        for d in sorted(graph[m]):
            visit(d, [*path, m])
        seen[m] = 2

    for m in sorted(graph):
        visit(m, [])


def test_the_old_name_of_each_lab_module_imports_the_same_module():
    """In a fresh interpreter, where neither name has been imported: each old name warns,
    gives the lab's module object, and leaves that module's own spec on it. (A module whose
    extra is not installed here is left out: its import fails under either name.)"""
    need("stable_baselines3")
    missing = {
        m
        for m, extra in {"tune": "optuna", "rllib": "ray", "zoo": "rl_zoo3"}.items()
        if importlib.util.find_spec(extra) is None
    }
    names = sorted(roller_racer.MOVED_TO_LAB - missing)
    code = (
        "import importlib, json, warnings\n"
        "out = {}\n"
        f"for name in {names!r}:\n"
        "    with warnings.catch_warnings(record=True) as w:\n"
        "        warnings.simplefilter('always')\n"
        "        old = importlib.import_module('roller_racer.' + name)\n"
        "    new = importlib.import_module('roller_racer.lab.' + name)\n"
        "    said = [str(x.message) for x in w if x.category is DeprecationWarning]\n"
        "    out[name] = [old is new, new.__spec__.name, new.__name__, said]\n"
        "print(json.dumps(out))\n"
    )
    out = json.loads(
        subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        ).stdout
    )
    assert sorted(out) == names
    for name in names:
        new = f"roller_racer.lab.{name}"
        said = [f"roller_racer.{name} is now {new}; the old name will go"]
        assert out[name] == [True, new, new, said], name


def test_an_old_name_that_was_never_a_module_is_still_an_import_error():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ModuleNotFoundError):
            __import__("roller_racer.no_such_module")
