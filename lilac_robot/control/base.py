# Exercised by tests/test_control_endeff.py, tests/test_control_imitation.py
"""The controller contract: what a person (or simulated user) does, and what reaches the robot.

Everything a person can do reaches a controller as a `UserInput`; a controller answers each with a
`Command` for the robot (`robot.base.Command`, which then passes through the safety filter). A
controller also exposes its current *control space* so displays can draw it and simulated users
can choose z.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from lilac_robot.errors import UserInputError
from lilac_robot.robot.base import Command, Observation
from lilac_robot.robot.kinematics import twist_view


@dataclass(frozen=True)
class UserInput:
    """One control step of human input.

    Attributes:
        z: (2,) joystick position in [-1, 1]^2 (x right, y up on the stick).
        gripper_toggle: pressed this step: open a closed gripper or close an open one.
        end_correction: pressed this step: drop back to the instruction's control space.
        cycle_mode: pressed this step: next end-effector control mode.
        stop: pressed this step: stop the session (the robot is halted first).
        utterance: text the person said or typed this step, if any (a spoken "stop" halts the
            arm but keeps the session, `control.stop`).
        takeover: pressed this step: take the arm over from the controller under test, or hand it
            back (`control.takeover`).
    """

    z: np.ndarray = field(default_factory=lambda: np.zeros(2))
    gripper_toggle: bool = False
    end_correction: bool = False
    cycle_mode: bool = False
    stop: bool = False
    utterance: str | None = None
    takeover: bool = False


@dataclass(frozen=True)
class ControlSpace:
    """The linear map from joystick z to tool twist that a controller currently offers.

    twist_base = basis_twist_base.T @ z, with basis_twist_base of shape (2, 6): row i is the twist
    (m/s, rad/s, base frame) that full deflection z_i = 1 produces. `label` names what defines the
    space for a display ("instruction: put the banana in the basket", "mode [x, y]", ...);
    `utterance` is the utterance whose space it is (as the controller accepted it), None when no
    utterance defines it (end-effector modes, no language): what a simulated user checks to know
    that what it said was heard.
    """

    basis_twist_base: np.ndarray
    label: str
    utterance: str | None = None
    basis_joint: np.ndarray | None = None

    def joint_velocities(self, z: np.ndarray) -> np.ndarray | None:
        """The (7,) joint velocities (rad/s) a joint-space space maps `z` to, basis_joint.T @ z;
        None for a twist space (basis_joint None)."""
        return None if self.basis_joint is None else self.basis_joint.T @ np.asarray(z, dtype=float)

    def twist(self, z: np.ndarray) -> np.ndarray:
        """The (6,) twist this space maps joystick `z` (2,) to: basis_twist_base.T @ z."""
        return self.basis_twist_base.T @ np.asarray(z, dtype=float)


@dataclass(frozen=True)
class ControllerStatus:
    """What a controller currently does, for on-screen overlays and session logs.

    Attributes:
        controller: the controller's name ("lilac", "endeff", ...).
        instruction: the utterance defining the task-level control space, if any.
        correction: the correction in force on top of the instruction, if any.
        exemplar: the training exemplar the utterance in force was mapped onto, if any.
        alpha: the gate value of the utterance in force (1 instruction, 0.5 in-between, 0 correction).
        mode: the end-effector control mode ("[x, y]", ...), if the controller has modes.
        message: the latest notice for the person (a rejected utterance and its closest exemplars).
        stopped: a spoken stop holds the arm still (`control.stop`).
        intervening: a takeover controller drives the arm instead of the one under test
            (`control.takeover`).
    """

    controller: str
    instruction: str | None = None
    correction: str | None = None
    exemplar: str | None = None
    alpha: float | None = None
    mode: str | None = None
    message: str | None = None
    stopped: bool = False
    intervening: bool = False


@runtime_checkable
class Controller(Protocol):
    """Maps user input and the latest observation to a robot command, once per control step."""

    name: str

    def reset(self, observation: Observation) -> None:
        """Forget utterances, modes and gripper state; start a new episode."""
        ...

    def step(self, user_input: UserInput, observation: Observation) -> Command:
        """Apply this step's input and return the command to send."""
        ...

    def control_space(self, observation: Observation) -> ControlSpace | None:
        """The current z -> twist map, or None when the controller acts on its own (imitation)."""
        ...

    def status(self) -> ControllerStatus:
        """What the controller does now (instruction, correction, exemplar, alpha, mode)."""
        ...


def twist_basis(action_space: str, observation: Observation, action_basis: np.ndarray, control_rate_hz: float) -> np.ndarray:
    """(2, 6) twist basis (m/s, rad/s per unit z, base frame) of a control space given in a model's
    action units per control step: for `ee-delta` the basis times the rate f; for `joint-delta`
    (a joint-space space, LILA's) its twist view at the observed joints, (J(q) B^T)^T f
    (`kinematics.twist_view`), the motion each stick axis gives the hand right now."""
    basis = np.asarray(action_basis, dtype=float)
    if action_space == "ee-delta":
        return basis * control_rate_hz
    if action_space == "joint-delta":
        return twist_view(observation.joint_positions, basis).T * control_rate_hz
    raise UserInputError(f"no control space for {action_space!r} actions; train with --action-space ee-delta or joint-delta")
