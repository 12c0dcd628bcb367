"""Every module of the package has a test: a file of its own, or test files named at its top.

A module `lilac_robot/pkg/name.py` has a test file of its own when `tests/**/test_name.py` or
`tests/**/test_pkg_name.py` exists (leading underscores dropped). Otherwise its first line is

    # Exercised by tests/test_a.py, tests/test_b.py

and each named file must exist and *reach* the module: starting from what the test file imports
(anywhere in it, lazy imports included) or names as a dotted module string (`python -m
lilac_robot.cli ...`), the package's own imports lead to it. The command line's dynamic loading is
part of that graph (`DYNAMIC_IMPORTS`). Reaching a module is necessary for exercising it, not
proof; which test files to name was chosen from the files that import the module or run its
command.
"""

from __future__ import annotations

import ast
import re
from collections import deque
from functools import cache
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
PACKAGE_ROOT = REPO_ROOT / "lilac_robot"
TESTS_ROOT = REPO_ROOT / "tests"
HEADER = re.compile(r"^# Exercised by (tests/\S+\.py(?:, tests/\S+\.py)*)$")
# Modules loaded by name at run time, not by an import statement: module -> prefix of what it loads.
DYNAMIC_IMPORTS = {
    "lilac_robot.cli": "lilac_robot.cli.",  # build_parser registers every command module
    "lilac_robot.cli.bench": "lilac_robot.bench.",  # `lilac bench NAME` imports lilac_robot.bench.NAME
    "lilac_robot.bench._children": "lilac_robot.bench._child_",  # run_child runs _child_<script>.py
}


def dotted(path: Path) -> str:
    """lilac_robot/world/scene.py -> lilac_robot.world.scene; a package's __init__.py -> the package."""
    return ".".join(path.relative_to(REPO_ROOT).with_suffix("").parts).removesuffix(".__init__")


MODULES = {dotted(path): path for path in sorted(PACKAGE_ROOT.rglob("*.py"))}


def references(path: Path) -> set[str]:
    """The package modules a file imports (anywhere in it) or names in a string."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value in MODULES:
            found.update((node.value, f"{node.value}.__main__"))  # `-m package` runs its __main__
    return found & MODULES.keys()


@cache
def imports_of(module: str) -> frozenset[str]:
    """What `module` imports, its dynamic loading included."""
    found = references(MODULES[module])
    prefix = DYNAMIC_IMPORTS.get(module)
    if prefix is not None:
        found.update(name for name in MODULES if name.startswith(prefix) and "." not in name[len(prefix) :])
    return frozenset(found)


@cache
def reached_by(test_file: Path) -> frozenset[str]:
    """Every package module reachable from what `test_file` imports."""
    reached = references(test_file)
    queue = deque(reached)
    while queue:
        for name in imports_of(queue.popleft()) - reached:
            reached.add(name)
            queue.append(name)
    return frozenset(reached)


def own_test_file(module_path: Path) -> Path | None:
    parts = [part.lstrip("_") for part in module_path.relative_to(PACKAGE_ROOT).with_suffix("").parts]
    names = {f"test_{parts[-1]}.py", f"test_{'_'.join(parts)}.py"}
    return next((path for path in sorted(TESTS_ROOT.rglob("test_*.py")) if path.name in names), None)


def named_test_files(module_path: Path) -> list[str] | None:
    """The files the module's first line names, or None without such a line."""
    first_line = module_path.read_text(encoding="utf-8").split("\n", 1)[0]
    match = HEADER.match(first_line)
    return None if match is None else match.group(1).split(", ")


def test_every_module_has_a_test_file_of_its_own_or_names_test_files_that_reach_it() -> None:
    problems: list[str] = []
    for name, path in MODULES.items():
        if path.name == "__init__.py" or own_test_file(path) is not None:
            continue
        where = path.relative_to(REPO_ROOT)
        named = named_test_files(path)
        if named is None:
            problems.append(f"{where}: no tests/test_{path.stem.lstrip('_')}.py and no '# Exercised by tests/...' first line")
            continue
        for test_name in named:
            test_path = REPO_ROOT / test_name
            if not test_path.is_file():
                problems.append(f"{where}: names {test_name}, which does not exist")
            elif name not in reached_by(test_path):
                problems.append(f"{where}: names {test_name}, which neither imports it nor anything that leads to it")
    assert not problems, "\n".join(problems)


def test_the_reach_of_a_test_follows_imports_and_the_command_lines_loading() -> None:
    """The checker itself: a test of the CLI reaches a command module and what its handler imports;
    one of the models reaches no command module."""
    cli_test = TESTS_ROOT / "test_cli.py"
    assert {"lilac_robot.cli.__main__", "lilac_robot.cli.train", "lilac_robot.models.training"} <= reached_by(cli_test)
    assert not any(name.startswith("lilac_robot.cli") for name in reached_by(TESTS_ROOT / "test_models_properties.py"))
    assert own_test_file(PACKAGE_ROOT / "robot" / "safety.py") == TESTS_ROOT / "test_safety.py"
    assert own_test_file(PACKAGE_ROOT / "world" / "marbles.py") is None
