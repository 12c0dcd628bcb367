# Exercised by tests/test_aggregation.py
"""One aggregation rollout: a simulated user steers the model under test, the expert takes the arm over
when the user is stuck, and every visited state is labelled with the expert's command.

The episode runs through the same session loop, safety filter and simulated user as an evaluation
(`evaluation.runner.EpisodeRunner`), with two differences:

* the controller is `TakeoverController(model's controller, PlanController(what the user wants))`,
  and the user is wrapped in `TakeoverRule`: once the user has been stuck for `TAKEOVER_AFTER_S`
  (or would give up), it presses takeover, drives exactly the command it wants (the scripted
  expert's) for `TAKEOVER_S`, and takes the arm back to the model (`SimulatedUser.resume`). So a rollout visits the states the model leads users into and, past each
  stall, the rest of the task, instead of ending at the first stall;
* the user speaks the instruction only (no corrections: the instruction's control space is what
  aggregation improves, for LILA and LILAC alike) and phrases it from the training annotations, so
  the evaluation vocabulary stays unseen by anything that shapes training.

The labelled episode (`Episode.labels == "expert"`): row t holds the state observed at step t and,
as its action, the expert's command for that state (what the user wanted, `SimulatedUser.want`):
ee-delta = twist x period, joint-delta = the IK's joint step for that twist from the recorded
joints; the gripper command is the expert's too. `Episode.intervention` marks the steps the expert
drove.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np

from lilac_robot.control.base import Controller, ControlSpace, UserInput
from lilac_robot.control.plan import PlanController
from lilac_robot.control.takeover import TakeoverController
from lilac_robot.data.annotations import sample_utterances
from lilac_robot.data.episode import Episode
from lilac_robot.data.recording import episode_from_observations
from lilac_robot.evaluation.plan import EpisodeSpec
from lilac_robot.evaluation.records import EpisodeRecord
from lilac_robot.evaluation.runner import EpisodeRunner
from lilac_robot.robot.base import Command, Observation
from lilac_robot.robot.safety import SafetyFilter
from lilac_robot.robot.twist_ik import TwistIK
from lilac_robot.teleop.factory import build_controller
from lilac_robot.teleop.input import InputSource
from lilac_robot.users.simulated import SimulatedUser
from lilac_robot.users.vocabulary import Vocabulary
from lilac_robot.world.objects import TRACKED_OBJECTS
from lilac_robot.world.arm import gripper_closed

TAKEOVER_AFTER_S: Final[float] = 1.0
TAKEOVER_S: Final[float] = 1.5
USER_METHOD: Final[str] = "lila"  # the user's traits during rollouts: the instruction only, no corrections
UTTERANCES_PER_EPISODE: Final[int] = 4


class TakeoverRule:
    """An `InputSource` around a simulated user that takes the arm over when the user is stuck."""

    def __init__(
        self,
        user: SimulatedUser,
        gripper_closed: Callable[[], bool],
        control_rate_hz: float,
        after_s: float = TAKEOVER_AFTER_S,
        hold_s: float = TAKEOVER_S,
    ) -> None:
        self.user = user
        self.gripper_closed = gripper_closed
        self.after_s = after_s
        self.hold_steps = max(1, int(round(hold_s * control_rate_hz)))
        self.takeovers = 0
        self._remaining = 0

    def poll(self, observation: Observation, control_space: ControlSpace | None) -> UserInput:
        """The user's input, or a takeover press, or nothing while the expert drives."""
        decision = self.user.poll(observation, control_space)  # the user keeps watching while the expert drives
        if self._remaining > 0:
            self._remaining -= 1
            if self._remaining > 0:
                return UserInput()
            self.user.resume(self.gripper_closed())
            return UserInput(takeover=True)
        if decision.stop or self.user.stuck_s >= self.after_s:
            self.takeovers += 1
            self._remaining = self.hold_steps
            return UserInput(takeover=True)
        return decision

    def close(self) -> None:
        """Nothing to release."""
        self.user.close()


@dataclass(frozen=True)
class LabelledRollout:
    """A rollout's evaluation record (unaided: success with no takeover), its labelled episode and
    how often the expert took over."""

    record: EpisodeRecord
    episode: Episode
    takeovers: int

    @property
    def unaided_success(self) -> bool:
        """Succeeded without the expert taking over once."""
        return self.record.success and self.takeovers == 0


class AggregationRunner(EpisodeRunner):
    """Runs labelled rollouts of the latent-action run `run_dir` (`EpisodeSpec.method` is the user's)."""

    def __init__(
        self, run_dir: Path, kind: str, vocabulary: Vocabulary, phrasings: Mapping[str, list[str]], control_rate_hz: float
    ) -> None:
        super().__init__({}, vocabulary, control_rate_hz)
        self.run_dir, self.kind, self.phrasings = Path(run_dir), kind, phrasings
        self._model_controller: Controller | None = None
        self._controller: TakeoverController | None = None
        self._rule: TakeoverRule | None = None
        self._ik = TwistIK(1.0 / control_rate_hz)

    def controller_for(self, spec: EpisodeSpec) -> Controller:
        """The model's controller, taken over by the user's own plan (the command it wants, which
        it computed while being polled for this step's observation)."""
        if self._model_controller is None:
            self._model_controller = build_controller(self.kind, self.run_dir)
        self._controller = TakeoverController(self._model_controller, PlanController(self._wanted, name="expert"))
        return self._controller

    def _wanted(self, observation: Observation) -> Command:
        assert self._rule is not None and self._rule.user.want is not None
        return self._rule.user.want

    def input_source(self, user: SimulatedUser, robot: SafetyFilter) -> InputSource:
        """The user behind the takeover rule."""
        self._rule = TakeoverRule(user, lambda: gripper_closed(robot.last_gripper), self.control_rate_hz)
        return self._rule

    def run_labelled(self, spec: EpisodeSpec) -> LabelledRollout:
        """Run `spec` and label it (module docstring)."""
        observations: list[Observation] = []
        wants: list[np.ndarray] = []
        grippers: list[float] = []
        intervened: list[bool] = []
        final: list[Observation] = []

        def collect(info, user: SimulatedUser, _world) -> None:
            assert user.want is not None and self._controller is not None
            observations.append(info.observation)
            wants.append(np.asarray(user.want.twist_base, dtype=float))
            grippers.append(float(user.want.gripper))
            intervened.append(self._controller.intervening and not info.user_input.takeover)  # a press step commands zero
            final[:] = [info.next_observation]

        record = self.run(spec, on_step=collect)
        assert self._rule is not None
        episode = self._episode(spec, observations + final, wants, grippers, intervened)
        return LabelledRollout(record, episode, self._rule.takeovers)

    def _episode(
        self, spec: EpisodeSpec, observations: list[Observation], wants: list[np.ndarray], grippers: list[float], intervened: list[bool]
    ) -> Episode:
        period = 1.0 / self.control_rate_hz
        rng = np.random.default_rng([spec.seed, 1])
        episode = episode_from_observations(
            observations,
            grippers + [grippers[-1]],
            intent=spec.task,
            source="expert",
            control_rate_hz=self.control_rate_hz,
            object_names=TRACKED_OBJECTS,
            utterances=sample_utterances(dict(self.phrasings), spec.task, UTTERANCES_PER_EPISODE, rng),
            seed=spec.seed,
            metadata={"kind": "aggregated", "labels": "expert", "users": spec.users, "model": self.kind},
            keep_last=False,
        )
        episode.actions_ee_delta[:] = np.asarray(wants) * period
        for row, (observation, want) in enumerate(zip(observations, wants)):
            self._ik.forget_residual()
            episode.actions_joint_delta[row] = self._ik.joint_velocities(observation.joint_positions, want) * period
        episode.intervention = np.asarray(intervened, dtype=bool)
        return episode
