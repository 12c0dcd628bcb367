"""`lilac ...`: the command line. Thin: it parses arguments and calls the layers below.

Each module in this package registers one top-level command through `register(subparsers)` and
imports heavy dependencies (torch, mujoco) inside its handler, so `lilac --help` stays fast.
A handler returns an exit code (or None for 0). A `UserInputError` becomes one line on stderr and
exit code 2; Ctrl-C becomes exit code 130 after the handler has cleaned up.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys
from collections.abc import Sequence

from lilac_robot import __version__
from lilac_robot.errors import UserInputError


def _configure_environment() -> None:
    # Offscreen rendering and no hub downloads, unless the user chose otherwise.
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
    # sentence-transformers imports scikit-learn, whose joblib registers a loky semaphore in every
    # process that the resource tracker then reports as leaked at exit; lilac-robot never uses
    # joblib's processes (its workers come from `processes`), so joblib's multiprocessing stays off.
    os.environ.setdefault("JOBLIB_MULTIPROCESSING", "0")


def build_parser() -> argparse.ArgumentParser:
    """The `lilac` parser with every command module's subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="lilac",
        description="Shared autonomy with language corrections (LILAC): train, teleoperate, evaluate.",
    )
    parser.add_argument("--version", action="version", version=f"lilac-robot {__version__}")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    package_path = os.path.dirname(__file__)
    for module_info in sorted(pkgutil.iter_modules([package_path]), key=lambda m: m.name):
        if module_info.name.startswith("_"):  # _common, __main__
            continue
        module = importlib.import_module(f"{__name__}.{module_info.name}")
        module.register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `lilac` console script."""
    _configure_environment()
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code = args.handler(args)
    except UserInputError as error:
        print(f"lilac: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("lilac: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader of stdout went away (`lilac data info D | head`): not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # so the exit-time flush cannot raise again
        return 0
    return int(code or 0)


if __name__ == "__main__":
    sys.exit(main())
