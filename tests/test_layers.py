"""The layer contract of docs/architecture.md, held by reading every import of the package.

The architecture page lists the layers, lowest first, as numbered lines ("4. world"). Every
`import lilac_robot.X...` / `from lilac_robot.X... import ...` anywhere in a module -- at the top,
inside a function, under `TYPE_CHECKING` -- must name a package X of a *lower* layer than the
importing module's own package, or X itself.
"""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
PACKAGE_ROOT = REPO_ROOT / "lilac_robot"
ARCHITECTURE = REPO_ROOT / "docs" / "architecture.md"
LAYER_LINE = re.compile(r"^ {4}(\d+)\. ([a-z_]+(?:, [a-z_]+)*)$")


def documented_layers(text: str) -> dict[str, int]:
    """Package -> layer number from the page's numbered layer list."""
    layers: dict[str, int] = {}
    for line in text.splitlines():
        match = LAYER_LINE.match(line)
        if match:
            for name in match.group(2).split(", "):
                assert name not in layers, f"{name} is listed twice in the layer list"
                layers[name] = int(match.group(1))
    return layers


def top_package(module_path: Path) -> str:
    """lilac_robot/world/scene.py -> 'world'; lilac_robot/io.py -> 'io'; lilac_robot/__init__.py -> ''."""
    parts = module_path.relative_to(PACKAGE_ROOT).parts
    return "" if parts == ("__init__.py",) else parts[0].removesuffix(".py")


def imported_modules(module_path: Path) -> list[tuple[int, str]]:
    """(line, absolute dotted name) of every import in the file, relative ones resolved."""
    tree = ast.parse(module_path.read_text(encoding="utf-8"), filename=str(module_path))
    dotted_self = ".".join(module_path.relative_to(REPO_ROOT).with_suffix("").parts)
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.extend((node.lineno, alias.name) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = dotted_self.split(".")
                anchor = anchor[: len(anchor) - node.level + (module_path.name == "__init__.py")]
                base = ".".join(anchor + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            found.append((node.lineno, base))
            if base == "lilac_robot":  # `from lilac_robot import world` imports the package world
                found.extend((node.lineno, f"lilac_robot.{alias.name}") for alias in node.names)
    return found


def upward_imports(layers: dict[str, int]) -> list[str]:
    """Every import against the layer list, as 'file:line: a (layer i) imports b (layer j)'."""
    problems: list[str] = []
    for module_path in sorted(PACKAGE_ROOT.rglob("*.py")):
        own = top_package(module_path)
        if own and own not in layers:
            problems.append(f"{module_path.relative_to(REPO_ROOT)}: package {own} is in no layer of docs/architecture.md")
            continue
        own_layer = layers.get(own, 0)
        for line, name in imported_modules(module_path):
            parts = name.split(".")
            if parts[0] != "lilac_robot" or len(parts) < 2 or parts[1] == own or parts[1] == "__version__":
                continue
            target = parts[1]
            where = f"{module_path.relative_to(REPO_ROOT)}:{line}"
            if target not in layers:
                problems.append(f"{where}: imports {name}, whose package is in no layer")
            elif layers[target] >= own_layer:
                problems.append(f"{where}: {own or 'lilac_robot'} (layer {own_layer}) imports {name} (layer {layers[target]})")
    return problems


def test_the_architecture_page_lists_every_package_of_the_code() -> None:
    layers = documented_layers(ARCHITECTURE.read_text(encoding="utf-8"))
    packages = {top_package(path) for path in PACKAGE_ROOT.rglob("*.py")}  # modules and (namespace) packages
    packages.discard("")
    assert packages - set(layers) == set(), "packages missing from the layer list of docs/architecture.md"
    assert set(layers) - packages == set(), "the layer list names packages that do not exist"


def test_no_module_imports_its_own_layer_or_a_higher_one() -> None:
    layers = documented_layers(ARCHITECTURE.read_text(encoding="utf-8"))
    assert len(layers) > 10, "the layer list of docs/architecture.md was not found"
    problems = upward_imports(layers)
    assert problems == [], "imports against the layers of docs/architecture.md:\n" + "\n".join(problems)


@pytest.mark.parametrize(
    ("source", "expected"),
    [
        ("import lilac_robot.robot.sim\n", "lilac_robot.robot.sim"),
        ("def f():\n    from lilac_robot.robot import sim\n", "lilac_robot.robot"),
        ("from lilac_robot import robot\n", "lilac_robot.robot"),
        ("from ..robot.sim import SimRobot\n", "lilac_robot.robot.sim"),
    ],
)
def test_the_reader_sees_lazy_package_and_relative_imports(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, source: str, expected: str
) -> None:
    """The checker itself: a world module importing robot in each way is reported as upward."""
    package = tmp_path / "lilac_robot"
    (package / "world").mkdir(parents=True)
    module = package / "world" / "probe.py"
    module.write_text(source, encoding="utf-8")
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE_ROOT", package)
    monkeypatch.setattr(sys.modules[__name__], "REPO_ROOT", tmp_path)
    assert expected in [name for _, name in imported_modules(module)]
    problems = upward_imports({"world": 4, "robot": 5})
    assert len(problems) == 1 and "world (layer 4) imports lilac_robot.robot" in problems[0]


MAX_MODULE_LINES = 400


def test_no_module_of_the_package_exceeds_400_lines() -> None:
    """One concept per module: a module that grows past 400 lines is split (issue 14's rule)."""
    too_long = {
        str(path.relative_to(REPO_ROOT)): lines
        for path in sorted(PACKAGE_ROOT.rglob("*.py"))
        if (lines := len(path.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES
    }
    assert not too_long, f"modules over {MAX_MODULE_LINES} lines: {too_long}"
