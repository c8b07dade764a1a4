"""The env library stands apart from the lab (issue #32, item 4, as far as it goes today).

The library is what a user of the env imports: the envs, the SB3 adapter, the parameters,
the gaits, the analysis and the bound, the renderer, the policies and the tasks. The lab is
everything else in the package: training, comparison, the benchmarks, the robustness study,
the adaptive stroke and the teacher, tuning, RLlib, the zoo hook and the command line. No
library module may import a lab module, not even inside a function, and importing the
library must load none. No module of the package, library or lab, takes part in an import
circle.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import roller_racer

from extras import need

PACKAGE = Path(roller_racer.__file__).parent
LIBRARY = {
    "__init__",
    "analysis",
    "dynamics",
    "env",
    "gaits",
    "optimal",
    "params",
    "policies",
    "render",
    "sb3",
    "sections",
    "tasks",
}


def _imports(path: Path) -> set[str]:
    """The package modules that ``path`` imports anywhere (function bodies included); a name
    imported from the package itself (``from roller_racer import RollerRacerEnv``) is an
    import of ``__init__``."""
    modules = {p.stem for p in PACKAGE.glob("*.py")} | {"_core"}
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            parts = node.module.split(".")
            if parts[0] != "roller_racer":
                continue
            if len(parts) > 1:
                names.add(parts[1])
            else:
                names.update(a.name if a.name in modules else "__init__" for a in node.names)
        elif isinstance(node, ast.Import):
            names.update(
                a.name.split(".")[1] for a in node.names if a.name.startswith("roller_racer.")
            )
    return names & modules - {"_core"}


def test_every_module_of_the_package_is_either_library_or_lab():
    modules = {p.stem for p in PACKAGE.glob("*.py")}
    assert LIBRARY <= modules, LIBRARY - modules
    lab = modules - LIBRARY
    # the lab as the issue lists it: if a module is added, say which side it is on
    assert lab == {
        "adaptive",
        "agents",
        "throughput",
        "benchmark",
        "benchmark_random",
        "grid",
        "cli",
        "compare",
        "reproduce",
        "rllib",
        "robustness",
        "teacher",
        "train",
        "tune",
        "zoo",
    }


def test_no_library_module_imports_the_lab_even_inside_a_function():
    for name in sorted(LIBRARY):
        lab = _imports(PACKAGE / f"{name}.py") - LIBRARY
        assert not lab, f"roller_racer.{name} imports lab module(s) {sorted(lab)}"


def test_importing_the_library_loads_no_lab_module():
    need("stable_baselines3")  # roller_racer.sb3
    need("casadi")  # roller_racer.optimal's solver, loaded when it solves
    code = (
        "import sys\n"
        + "".join(f"import roller_racer.{m}\n" for m in sorted(LIBRARY - {"__init__"}))
        + "print(' '.join(sorted(m for m in sys.modules if m.startswith('roller_racer.'))))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.split()
    loaded = {m.split(".")[1] for m in out}
    assert loaded - {"_core"} <= LIBRARY, sorted(loaded - LIBRARY - {"_core"})
    assert loaded >= LIBRARY - {"__init__"}


def test_the_package_has_no_import_circle():
    """Not even through a function-local import: every module of the package, library and
    lab, sits above the modules it imports."""
    modules = {p.stem for p in PACKAGE.glob("*.py")}
    graph = {m: _imports(PACKAGE / f"{m}.py") - {m} for m in modules}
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
