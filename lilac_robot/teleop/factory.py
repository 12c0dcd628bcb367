# Exercised by tests/test_session.py, tests/test_session_lilac.py
"""Build what a session needs from names and paths: controllers from runs, robots from options.

Shared by `lilac teleop`, `lilac replay`, `lilac record` and `lilac bench teleop`, so a logged
session's header is enough to rebuild the same controller and robot.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Final

from lilac_robot.control.base import Controller
from lilac_robot.control.endeff import DEFAULT_ANGULAR_SPEED_RADPS, DEFAULT_LINEAR_SPEED_MPS, EndEffectorController
from lilac_robot.errors import UserInputError
from lilac_robot.methods import METHODS
from lilac_robot.robot.safety import SafetyFilter
from lilac_robot.robot.safety_limits import SafetyLimits


def require_controller(name: str) -> str:
    """A known controller name."""
    if name not in METHODS:
        raise UserInputError(f"unknown controller {name!r}; choose one of: {', '.join(METHODS)}")
    return name


def resolve_run(run_dir: Path | None, controller: str) -> Path:
    """The run directory holding the controller's model: RUN itself, or RUN/<controller>."""
    if run_dir is None:
        raise UserInputError(f"the {controller} controller needs a trained model; pass --run with a folder from lilac train")
    run_dir = Path(run_dir)
    if (run_dir / "config.json").is_file():
        return run_dir
    if (run_dir / controller / "config.json").is_file():
        return run_dir / controller
    raise UserInputError(
        f"{run_dir} has no {controller} model (no config.json there or in {run_dir / controller}); train one with lilac train --model {controller}"
    )


def build_controller(
    name: str,
    run_dir: Path | None = None,
    *,
    limits: SafetyLimits | None = None,
    linear_speed_mps: float = DEFAULT_LINEAR_SPEED_MPS,
    angular_speed_radps: float = DEFAULT_ANGULAR_SPEED_RADPS,
) -> Controller:
    """The named controller; latent and imitation controllers load their model from `run_dir`."""
    require_controller(name)
    limits = limits if limits is not None else SafetyLimits()
    if name == "endeff":
        return EndEffectorController(
            linear_speed_mps,
            angular_speed_radps,
            max_linear_speed_mps=limits.max_linear_speed,
            max_angular_speed_radps=limits.max_angular_speed,
        )
    directory = resolve_run(run_dir, name)
    from lilac_robot.models.runtime import ImitationRuntime, LatentActionRuntime

    if name == "imitation":
        from lilac_robot.control.imitation import ImitationController

        return ImitationController(ImitationRuntime.load(directory))
    from lilac_robot.control.latent import LatentActionController

    runtime = LatentActionRuntime.load(directory)
    if runtime.kind != name:
        raise UserInputError(f"{directory} holds a {runtime.kind} model, not {name}; pass a run trained with lilac train --model {name}")
    return LatentActionController(runtime, name)  # type: ignore[arg-type]


def language_runtime(controller: Controller) -> Any | None:
    """The models runtime a language controller parses with (LILAC, LILA, imitation: it has
    `parse`, `teach` and `use_index`), or None (end-effector and no-language control)."""
    runtime = getattr(controller, "model", None) or getattr(controller, "policy", None)
    return runtime if hasattr(runtime, "use_index") and getattr(runtime, "kind", None) != "nolang" else None


def build_sim_robot(
    task: str | None, seed: int, control_rate_hz: float, limits: SafetyLimits | None = None, condition: str = "nominal"
) -> tuple[SafetyFilter, Any]:
    """A simulated robot in a fresh scene laid out by `seed` under `condition` (`world.layout`),
    behind a safety filter; and the `SimRobot` backend (its `world`, and its `task_status` when
    `task` is given)."""
    from lilac_robot.robot.sim import SimRobot
    from lilac_robot.world.layout import CONDITIONS
    from lilac_robot.world.scene import World

    if condition not in CONDITIONS:
        raise UserInputError(f"unknown scene condition {condition!r}; choose one of: {', '.join(CONDITIONS)}")
    backend = SimRobot(World(seed, condition, task), control_rate_hz=control_rate_hz, task=task)
    robot = SafetyFilter(backend, limits)
    robot.reset(seed)
    return robot, backend


def build_franka_robot(host: str | None, control_rate_hz: float, limits: SafetyLimits | None = None) -> SafetyFilter:
    """The real arm at `host` (libfranka protocol) behind a safety filter."""
    if not host:
        raise UserInputError("--robot franka needs --host with the robot's IP address or hostname")
    from lilac_robot.robot.franka import FrankaRobot

    return SafetyFilter(FrankaRobot(host, control_rate_hz=control_rate_hz), limits)


INPUT_DEVICES: Final[tuple[str, ...]] = ("gamepad", "keyboard", "spacemouse")


def build_device(name: str, gamepad_config: Path | None = None) -> Any:
    """Open the named stick-and-buttons device (raises `UserInputError` when it is missing)."""
    if name == "gamepad":
        from lilac_robot.teleop.gamepad import Gamepad

        return Gamepad(gamepad_config)
    if name == "keyboard":
        from lilac_robot.teleop.keyboard import Keyboard

        return Keyboard()
    if name == "spacemouse":
        from lilac_robot.teleop.spacemouse import SpaceMouse

        return SpaceMouse()
    raise UserInputError(f"unknown input device {name!r}; choose one of: {', '.join(INPUT_DEVICES)}")
