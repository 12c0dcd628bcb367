"""Benchmarks that compare commits run their work in a fresh interpreter on a chosen checkout.

`run_child(script, code_dir, arguments)` runs one of the `_child_*.py` scripts of this folder
with `PYTHONPATH=code_dir`, so `import lilac_robot` inside it loads that checkout's code (this
commit's or a baseline's); the scripts import nothing from `lilac_robot.bench` and use only
long-standing APIs, so they also run against earlier commits. A script reads its arguments as
JSON from argv[1] and writes its result as JSON to the file `arguments["result_path"]`.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from lilac_robot.errors import UserInputError

_RUNNER = "import runpy, sys; script = sys.argv.pop(1); runpy.run_path(script, run_name='__main__')"


def this_code_dir() -> Path:
    """The checkout holding the running `lilac_robot` package."""
    import lilac_robot

    return Path(lilac_robot.__file__).resolve().parents[1]


def checked_code_dir(path: Path) -> Path:
    """`path` resolved, or `UserInputError` if it holds no `lilac_robot` package."""
    if not (Path(path) / "lilac_robot" / "__init__.py").is_file():
        raise UserInputError(
            f"--baseline {path} holds no lilac_robot package; give a checkout of the project (e.g. git worktree add DIR COMMIT)"
        )
    return Path(path).resolve()


def run_child(script: str, code_dir: Path, arguments: dict) -> dict:
    """Run `_child_<script>.py` with the code in `code_dir` and return its JSON result."""
    path = Path(__file__).with_name(f"_child_{script}.py")
    env = dict(os.environ, PYTHONPATH=str(code_dir), HF_HUB_OFFLINE="1", TRANSFORMERS_OFFLINE="1")
    with tempfile.TemporaryDirectory(prefix="lilac-bench-") as tmp:
        result_path = Path(tmp) / "result.json"
        command = [sys.executable, "-c", _RUNNER, str(path), json.dumps(arguments | {"result_path": str(result_path)})]
        completed = subprocess.run(command, env=env, capture_output=True, text=True)
        if completed.returncode != 0 or not result_path.is_file():
            raise RuntimeError(f"{path.name} failed with the code in {code_dir}:\n{completed.stderr[-3000:]}")
        return json.loads(result_path.read_text())
