"""Latent-action controllers: LILAC (with the utterance stack), LILA, and no-language.

A latent-action model maps the 2-D joystick input z to an action through a control space that
depends on the state and (for LILA/LILAC) an utterance: a_hat = z_0 B_0 + z_1 B_1, with B the
(2, d) basis `basis(observation, parse)` in action units per control step. For the `ee-delta`
action space an action [dp (m), rotvec (rad)] over one model control period becomes a twist
(m/s, rad/s, base frame) as twist_base = action * f_model, f_model the model's control rate in Hz,
so the joystick commands the same velocity whatever rate the session runs at. A `joint-delta`
run (LILA's action space: joint displacements per step) commands joint velocities B^T z f
(`Command.joint_velocities`, sent through `SafetyFilter.command_joint_velocity`), and its control
space also carries their twist view at the current joints, J(q) B^T f, for users and displays.

The utterance lifecycle (LILAC):
    * the first accepted utterance is the instruction;
    * a later accepted utterance whose gate says alpha = 1 is a new instruction: it replaces the stack;
    * any other accepted utterance pushes a correction;
    * "end correction" pops the top correction (never the instruction);
    * a stop (`intents.STOP_INTENT`) commands zero motion at once and drops every correction,
      keeping only an instruction (alpha = 1) at the bottom of the stack; motion resumes when the
      stick is back at centre or a new utterance is accepted (`control.stop`).
LILA keeps one utterance: each accepted utterance replaces the last. No-language ignores
utterances but a stop (read from the words alone, `language.reading.says_stop`) and offers one
fixed control space. In every variant a rejected utterance (too far from every training
exemplar, or words that do not fit the match) leaves the control space as it was and is
reported, with its closest exemplars, in `status().message`.

An utterance parsed at step t changes the control space from step t + 1 on: the z of step t was
chosen by a person looking at the old space, so step t's command still uses the old space.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal, Protocol

import numpy as np

from lilac_robot.control.base import ControllerStatus, ControlSpace, UserInput, twist_basis
from lilac_robot.control.gripper import GripperToggle
from lilac_robot.control.stop import StopHold
from lilac_robot.errors import UserInputError
from lilac_robot.intents import STOP_INTENT
from lilac_robot.language.parser import ParseResult
from lilac_robot.language.reading import says_stop
from lilac_robot.methods import LATENT_METHODS
from lilac_robot.robot.base import ARM_DOF, TWIST_DIM, Command, Observation

LatentVariant = Literal["lilac", "lila", "nolang"]
INSTRUCTION_ALPHA = 1.0


class LatentDecoder(Protocol):
    """The part of `LatentActionRuntime` a controller uses."""

    kind: str
    action_space: str
    control_rate_hz: float

    def parse(self, text: str) -> ParseResult: ...

    def basis(self, observation: Observation, parse: ParseResult | None) -> np.ndarray:
        """(2, d) basis in action units per control step: action = basis.T @ z."""
        ...


def describe_closest(closest: Sequence[Any], limit: int = 3) -> str:
    """'"a" (0.61), "b" (0.58)' from the parse's closest neighbours (exemplar, similarity attributes)."""
    return ", ".join(f'"{item.exemplar}" ({float(item.similarity):.2f})' for item in list(closest)[:limit])


def rejection_message(parse: ParseResult) -> str:
    """What a person is told about a rejected utterance: 'not understood: "U" (why); closest: ...'."""
    reason = (getattr(parse, "reason", None) or "").removeprefix("not understood: ")
    closest = describe_closest(parse.closest)
    return f'not understood: "{parse.utterance}"' + (f" ({reason})" if reason else "") + (f"; closest: {closest}" if closest else "")


class LatentActionController:
    """Joystick z -> twist through a learned control space chosen by language."""

    def __init__(self, model: LatentDecoder, variant: LatentVariant) -> None:
        if variant not in LATENT_METHODS:
            raise UserInputError(f"unknown latent-action controller {variant!r}; choose lilac, lila or nolang")
        if model.action_space not in ("ee-delta", "joint-delta"):
            raise UserInputError(f"no control space for {model.action_space!r} actions; train with --action-space ee-delta or joint-delta")
        self.model = model
        self.name: str = variant
        self.variant: LatentVariant = variant
        self.stack: list[ParseResult] = []
        self.rejected: ParseResult | None = None
        self.last_parse: ParseResult | None = None
        """The parse of the utterance given at the latest step (None if that step had none)."""
        self.gripper = GripperToggle()
        self.hold = StopHold(release_on_centre=True)
        self._to_twist = float(model.control_rate_hz)
        # The session asks for the control space and then steps with the same observation: the
        # space is computed once per (observation, utterance in force) and the step applies it.
        self._space_cache: tuple[Observation, ParseResult | None, ControlSpace] | None = None

    # -- the utterance lifecycle -------------------------------------------------------------
    def _apply_utterance(self, text: str) -> ParseResult | None:
        if self.variant == "nolang":
            if says_stop(text):
                self._stop()
            return None
        parse = self.model.parse(text)
        if parse.intent == STOP_INTENT:
            self._stop()
            return parse
        if not parse.accepted:
            self.rejected = parse
            return parse
        self.rejected = None
        self.hold.release()
        if self.variant == "lila" or not self.stack or parse.accepted_alpha >= INSTRUCTION_ALPHA:
            self.stack = [parse]
        else:
            self.stack.append(parse)
        return parse

    def _stop(self) -> None:
        """Zero motion from this step on; drop every correction (keep an instruction, alpha = 1)."""
        self.rejected = None
        self.stack = self.stack[:1] if self.stack and self.stack[0].accepted_alpha >= INSTRUCTION_ALPHA else []
        self.hold.engage()

    def _end_correction(self) -> None:
        if self.variant == "lilac" and len(self.stack) > 1:
            self.stack.pop()

    @property
    def active_parse(self) -> ParseResult | None:
        """The utterance whose control space is in force (top of the stack), if any."""
        return self.stack[-1] if self.stack else None

    @property
    def has_control_space(self) -> bool:
        """No-language always has one; LILA/LILAC only once an instruction was accepted."""
        return self.variant == "nolang" or bool(self.stack)

    # -- the Controller protocol -------------------------------------------------------------
    def reset(self, observation: Observation) -> None:
        """Forget every utterance and open the gripper."""
        self.stack = []
        self.rejected = None
        self.last_parse = None
        self._space_cache = None
        self.gripper.reset()
        self.hold.reset()

    def step(self, user_input: UserInput, observation: Observation) -> Command:
        """Command z through the space in force (exactly `control_space(observation).twist(z)`, the
        map displays and simulated users see), then apply this step's utterance / end-correction;
        zero twist while a spoken stop holds (from the step it is said, `control.stop`)."""
        gripper = self.gripper.update(user_input.gripper_toggle)
        space = self.control_space(observation)
        twist_base = space.twist(user_input.z) if space is not None else np.zeros(TWIST_DIM)
        joint_velocities = space.joint_velocities(user_input.z) if space is not None else None
        if joint_velocities is None and self.model.action_space == "joint-delta":
            joint_velocities = np.zeros(ARM_DOF)
        if user_input.end_correction:
            self._end_correction()
        self.last_parse = None
        if user_input.utterance is not None and user_input.utterance.strip():
            self.last_parse = self._apply_utterance(user_input.utterance.strip())
        if self.hold.holds(user_input.z):
            twist_base = np.zeros(TWIST_DIM)
            joint_velocities = None if joint_velocities is None else np.zeros(ARM_DOF)
        return Command(twist_base=twist_base, gripper=gripper, joint_velocities=joint_velocities)

    def control_space(self, observation: Observation) -> ControlSpace | None:
        """The (2, 6) twist basis of the utterance in force; None before the first instruction.

        basis_twist_base = model.basis(observation, parse) * control_rate_hz (an action is a
        displacement per control step, a twist is per second); for a joint-delta run, the twist
        view J(q) B^T of its joint-space basis (`control.base.twist_basis`), with the joint basis
        itself as `basis_joint`.
        """
        if not self.has_control_space:
            return None
        parse = self.active_parse
        cached = self._space_cache
        if cached is not None and cached[0] is observation and cached[1] is parse:
            return cached[2]
        action_basis = np.asarray(self.model.basis(observation, parse), dtype=float)
        basis = twist_basis(self.model.action_space, observation, action_basis, self._to_twist)
        joint_basis = action_basis * self._to_twist if self.model.action_space == "joint-delta" else None
        label = "no language" if parse is None else f"{'correction' if len(self.stack) > 1 else 'instruction'}: {parse.utterance}"
        space = ControlSpace(
            basis_twist_base=basis, label=label, utterance=None if parse is None else parse.utterance, basis_joint=joint_basis
        )
        self._space_cache = (observation, parse, space)
        return space

    def status(self) -> ControllerStatus:
        """Instruction, correction, exemplar and alpha in force, and any rejected utterance."""
        message = None
        if self.rejected is not None:
            message = rejection_message(self.rejected)
        elif self.hold.engaged:
            message = "stopped: let the stick back to centre" + ("" if self.variant == "nolang" else ", or say what to do,") + " to go on"
        elif not self.has_control_space:
            message = "type an instruction"
        parse = self.active_parse
        return ControllerStatus(
            controller=self.name,
            instruction=self.stack[0].utterance if self.stack else None,
            correction=self.stack[-1].utterance if len(self.stack) > 1 else None,
            exemplar=parse.exemplar if parse is not None else None,
            alpha=parse.alpha if parse is not None else None,
            message=message,
            stopped=self.hold.engaged,
        )
