"""The built wheel works on its own: installed into a fresh virtual environment outside the source
tree, `lilac --version`, `lilac data generate`, `lilac train` and `lilac parse` run there.

How the environment is made, and why it is both fast and honest:

* The wheel is built (`pip wheel --no-deps --no-build-isolation`) from a copy of the source tree
  in a temporary folder, so the build can neither read nor leave anything in the checkout.
* The fresh environment (`python -m venv --without-pip`, no system site-packages) gets the wheel
  itself installed by pip (`pip --python ENV install --no-deps --no-index WHEEL`): its files are
  copied in, its console script written, exactly as for a user.
* Its dependencies are *not* downloaded again (torch alone is ~700 MB unpacked; a full install
  takes minutes on this machine). Instead the test reads the wheel's own `Requires-Dist`,
  resolves it transitively (markers and extras evaluated) over the distributions installed in the
  project's environment, and links exactly that closure into the new site-packages: each
  distribution's files, from its RECORD, as symlinks (whole directories where no other
  distribution shares them). Nothing else is reachable: not the source tree, not the project's
  editable install, not the test-only packages (pytest, hypothesis), not any package the wheel
  forgot to declare. A dependency missing from the metadata therefore fails an import in the
  commands below, a declared one missing from this machine fails the resolution, and
  `pip check` in the new environment confirms every declared requirement, with its version
  range, is met. (`--system-site-packages` or a .pth pointing at the project's site-packages
  would instead hide a missing dependency, and would put the editable source tree on sys.path.)

Takes 45-85 s on the 2 shared cores (measured at load averages 5 and 9): wheel build 2-9 s,
environment and links 1-4 s, wheel install and `pip check` 2-6 s, `data generate` with one
demonstration per task 8-24 s, `train` (2 epochs) 16-21 s, `parse` 12-18 s.
"""

from __future__ import annotations

import email
import importlib.metadata as metadata
import json
import os
import shutil
import subprocess
import sys
import time
import zipfile
from collections import defaultdict
from pathlib import Path

from packaging.markers import Marker
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

from lilac_robot import __version__

REPO_ROOT = Path(__file__).resolve().parents[1]
NOT_SOURCE = shutil.ignore_patterns(
    ".venv", ".git", "__pycache__", "build", "dist", "*.egg-info", ".pytest_cache", ".hypothesis", "lilac-demo"
)


def _run(*command: str | Path, cwd: Path, env: dict[str, str] | None = None, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    """Run `command`, failing the test with its output unless it exits 0; prints how long it took (-s shows it)."""
    started = time.monotonic()
    result = subprocess.run([str(c) for c in command], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    print(f"{time.monotonic() - started:6.1f} s  {' '.join(Path(str(c)).name if i == 0 else str(c) for i, c in enumerate(command))[:100]}")
    assert result.returncode == 0, (
        f"{' '.join(map(str, command))} failed ({result.returncode}):\n{result.stdout[-2000:]}\n{result.stderr[-4000:]}"
    )
    return result


def build_wheel(out: Path) -> Path:
    """The project's wheel, built from a copy of the source tree in `out`."""
    source = out / "source"
    shutil.copytree(REPO_ROOT, source, ignore=NOT_SOURCE, symlinks=True)
    _run(sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index", "-w", out / "dist", source, cwd=out)
    (wheel,) = (out / "dist").glob("lilac_robot-*.whl")
    return wheel


def wheel_requirements(wheel: Path) -> list[Requirement]:
    """The wheel's own Requires-Dist (from its METADATA, not from the source tree)."""
    with zipfile.ZipFile(wheel) as archive:
        (name,) = [n for n in archive.namelist() if n.endswith(".dist-info/METADATA")]
        message = email.message_from_bytes(archive.read(name))
    return [Requirement(value) for value in message.get_all("Requires-Dist") or []]


def _applies(requirement: Requirement, extras: frozenset[str]) -> bool:
    marker: Marker | None = requirement.marker
    return marker is None or any(marker.evaluate({"extra": extra}) for extra in (extras or {""}))


def dependency_closure(requirements: list[Requirement]) -> list[metadata.Distribution]:
    """Every installed distribution the requirements need, transitively; fails naming a missing one."""
    installed = {canonicalize_name(d.metadata["Name"]): d for d in metadata.distributions()}
    needed: dict[str, set[str]] = {}
    pending = [(requirement, frozenset[str]()) for requirement in requirements]
    while pending:
        requirement, extras_of_parent = pending.pop()
        if not _applies(requirement, extras_of_parent):
            continue
        name = canonicalize_name(requirement.name)
        assert name in installed, f"{requirement} is declared but not installed here: run scripts/setup.sh"
        if name in needed and set(requirement.extras) <= needed[name]:
            continue
        needed.setdefault(name, set()).update(requirement.extras)
        extras = frozenset(needed[name])
        pending.extend((Requirement(r), extras) for r in installed[name].requires or [])
    return [installed[name] for name in sorted(needed)]


def link_distributions(distributions: list[metadata.Distribution], site_packages: Path) -> None:
    """Symlink each distribution's installed files (its RECORD) into `site_packages`, each under the
    shortest path prefix that no other installed distribution has files under: a whole package
    directory where it is the distribution's own, deeper where several share it (a namespace)."""
    owners: dict[tuple[str, ...], set[str]] = defaultdict(set)
    files = {}
    for distribution in metadata.distributions():
        name = distribution.metadata["Name"]
        parts = [file.parts for file in distribution.files or [] if file.parts[0] not in ("..", "__pycache__")]
        files[name] = parts
        for path in parts:
            for depth in range(1, len(path) + 1):
                owners[path[:depth]].add(name)
    linked: set[tuple[str, ...]] = set()
    for distribution in distributions:
        name, root = distribution.metadata["Name"], Path(distribution.locate_file(""))
        for path in files[name]:
            prefix = next((path[:depth] for depth in range(1, len(path) + 1) if owners[path[:depth]] == {name}), path)
            if prefix in linked or not (root.joinpath(*prefix)).exists():
                continue
            linked.add(prefix)
            target = site_packages.joinpath(*prefix)
            target.parent.mkdir(parents=True, exist_ok=True)
            target.symlink_to(root.joinpath(*prefix))


def test_the_wheel_installs_and_runs_outside_the_source_tree(tmp_path: Path) -> None:
    wheel = build_wheel(tmp_path)
    assert wheel.name == f"lilac_robot-{__version__}-py3-none-any.whl"
    with zipfile.ZipFile(wheel) as archive:
        names = archive.namelist()
    assert {f"lilac_robot-{__version__}.dist-info/licenses/LICENSE", f"lilac_robot-{__version__}.dist-info/licenses/NOTICE"} <= set(names)
    assert any(n.startswith("lilac_robot/data/annotations/") and n.endswith(".json") for n in names)
    assert "lilac_robot/users/vocabulary.json" in names and not any(n.startswith("tests/") for n in names)

    env_dir = tmp_path / "env"
    _run(sys.executable, "-m", "venv", "--without-pip", env_dir, cwd=tmp_path)
    python = env_dir / "bin" / "python"
    site_packages = Path(_run(python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])", cwd=tmp_path).stdout.strip())
    link_distributions(dependency_closure(wheel_requirements(wheel)), site_packages)
    _run(sys.executable, "-m", "pip", "--python", python, "install", "--no-deps", "--no-index", "--no-compile", wheel, cwd=tmp_path)
    _run(sys.executable, "-m", "pip", "--python", python, "check", cwd=tmp_path)

    work = tmp_path / "work"
    work.mkdir()
    env = {key: value for key, value in os.environ.items() if not key.startswith(("PYTHON", "VIRTUAL_ENV"))}
    env.update(
        PATH=f"{env_dir / 'bin'}{os.pathsep}{env.get('PATH', '')}", PYTHONNOUSERSITE="1", HF_HUB_OFFLINE="1", TRANSFORMERS_OFFLINE="1"
    )
    env.setdefault("MUJOCO_GL", "egl")
    imported = subprocess.run([python, "-c", "import pytest"], cwd=work, env=env, capture_output=True, text=True)
    assert imported.returncode != 0, "a test-only package is reachable from the fresh environment"
    location = _run(python, "-c", "import lilac_robot; print(lilac_robot.__file__)", cwd=work, env=env).stdout.strip()
    assert Path(location).is_relative_to(site_packages) and not Path(location).resolve().is_relative_to(REPO_ROOT)

    lilac = env_dir / "bin" / "lilac"
    assert _run(lilac, "--version", cwd=work, env=env).stdout.strip() == f"lilac-robot {__version__}"
    _run(lilac, "data", "generate", "--tasks", "all", "--demos-per-task", "1", "--out", "data", "--workers", "1", cwd=work, env=env)
    info = json.loads(_run(lilac, "data", "info", "data", "--json", cwd=work, env=env).stdout)
    assert info["by_intent"].keys() >= {"pick-banana", "pick-fruit-basket", "pick-cereal", "pour-cereal", "pour-coffee"}
    _run(lilac, "train", "--model", "lilac", "--data", "data", "--out", "run", "--epochs", "2", "--quiet", cwd=work, env=env)
    parsed = json.loads(_run(lilac, "parse", "--run", "run", "put the banana in the basket", cwd=work, env=env).stdout)
    assert parsed["utterance"] == "put the banana in the basket" and parsed["intent"] == "pick-banana"
    assert (parsed["accepted"] and parsed["alpha"] is not None) or parsed["reason"]
