# Exercised by tests/test_gym.py
"""Gymnasium environments, one per task: `lilac_robot/PickBanana-v0`, ... (see `ENV_IDS`).

Importing this module registers them, so either

    import lilac_robot.gym_env
    env = gymnasium.make("lilac_robot/PickBanana-v0")

or, without the import, gymnasium's module syntax
`gymnasium.make("lilac_robot.gym_env:lilac_robot/PickBanana-v0")`. (Registration is not done
by `import lilac_robot`, which would add gymnasium's ~0.2-0.5 s import to every `lilac` command.)

Action (7,) in [-1, 1]^6 x [0, 1]: the twist scaled per axis by the safety filter's default speed
limits (`SafetyLimits().max_linear_speed` m/s for the three linear axes,
`max_angular_speed` rad/s for the three angular ones), then the gripper (0 open .. 1 closed).
Every action passes through `SafetyFilter` (speed norms, workspace box) before it reaches
`SimRobot`; one step is one control period (10 Hz by default).

Observation (36,) float64, base frame: joint positions (7, rad), TCP position (3, m), TCP
quaternion (4, w x y z), gripper width (1, m), then the positions of `TRACKED_OBJECTS` (7 x 3, m).

Reward 1.0 on the step the task succeeds, else 0. `terminated` on success or on a failure other
than the time limit; `truncated` at the task's time limit. `info` holds `success` and
`failure_cause`. `reset(seed=s)` lays out scene s (a seed drawn from the env's generator if None).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Final

import gymnasium
import numpy as np
from gymnasium import spaces

from lilac_robot.intents import TASK_IDS
from lilac_robot.robot.base import Observation
from lilac_robot.robot.safety import SafetyFilter
from lilac_robot.world.objects import TRACKED_OBJECTS

if TYPE_CHECKING:
    from lilac_robot.world.render import Renderer

OBSERVATION_DIM: Final[int] = 7 + 3 + 4 + 1 + 3 * len(TRACKED_OBJECTS)
MAX_SEED: Final[int] = 2**31 - 1
OBSERVATION_BOUND: Final[float] = 10.0  # every entry (rad, m, unit quaternion) is far inside +-10


def env_id(task_id: str) -> str:
    """'pick-banana' -> 'lilac_robot/PickBanana-v0'."""
    return "lilac_robot/" + "".join(part.capitalize() for part in task_id.split("-")) + "-v0"


ENV_IDS: Final[dict[str, str]] = {task: env_id(task) for task in TASK_IDS}


def observation_vector(observation: Observation) -> np.ndarray:
    """The flat (36,) observation described in the module docstring."""
    objects_flat = [np.asarray(observation.object_positions_base[name], dtype=float) for name in TRACKED_OBJECTS]
    return np.concatenate(
        [
            observation.joint_positions,
            observation.ee_position_base,
            observation.ee_quat_base,
            [observation.gripper_width],
            *objects_flat,
        ]
    ).astype(np.float64)


class LilacTaskEnv(gymnasium.Env):
    """One LILAC task on the simulated robot; see the module docstring for spaces and rewards."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, task_id: str, control_rate_hz: float = 10.0, render_mode: str | None = None, condition: str = "nominal"):
        from lilac_robot.robot.sim import SimRobot
        from lilac_robot.world.scene import World

        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.task_id = task_id
        self.render_mode = render_mode
        self.backend = SimRobot(World(0, condition, task_id), control_rate_hz=control_rate_hz, task=task_id)
        # An agent's actions reach the simulated arm only through the safety filter (the per-axis
        # action box alone would allow sqrt(3) x the linear speed limit).
        self.robot = SafetyFilter(self.backend)
        self.metadata = {**self.metadata, "render_fps": int(round(control_rate_hz))}
        self._action_box = spaces.Box(
            low=np.array([-1.0] * 6 + [0.0], dtype=np.float32), high=np.array([1.0] * 7, dtype=np.float32), dtype=np.float32
        )
        self.action_space = self._action_box
        self.observation_space = spaces.Box(low=-OBSERVATION_BOUND, high=OBSERVATION_BOUND, shape=(OBSERVATION_DIM,), dtype=np.float64)
        limits = self.robot.limits
        self._scale = np.array([limits.max_linear_speed] * 3 + [limits.max_angular_speed] * 3)
        self._renderer: Renderer | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        scene_seed = seed if seed is not None else int(self.np_random.integers(0, MAX_SEED))
        observation = self.robot.reset(scene_seed)
        return observation_vector(observation), {"success": False, "failure_cause": None}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        action = np.clip(np.asarray(action, dtype=float), self._action_box.low, self._action_box.high)
        self.robot.command(action[:6] * self._scale, float(action[6]))
        status = self.backend.task_status
        truncated = status.failure_cause == "timeout"
        terminated = status.success or (status.failure_cause is not None and not truncated)
        info = {"success": status.success, "failure_cause": status.failure_cause}
        return observation_vector(self.robot.observe()), float(status.success), bool(terminated), bool(truncated), info

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            from lilac_robot.world.render import Renderer

            self._renderer = Renderer(self.backend.world, width=480, height=360, camera="front")
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.robot.close()


def register_envs() -> None:
    """Register one env id per task (idempotent)."""
    for task, identifier in ENV_IDS.items():
        if identifier not in gymnasium.registry:
            gymnasium.register(id=identifier, entry_point=f"{__name__}:LilacTaskEnv", kwargs={"task_id": task})


register_envs()
