# Exercised by tests/test_study_design.py, tests/test_study_simulated.py
"""Simulated participants: the protocol run end to end with simulated users (`lilac study simulate`).

Participant `sim-NN` (enrolment index i = NN - 1) is the simulated user
`users.profiles.profile_for_episode(users, i)` (the population round-robin, or the oracle). Every
episode is `evaluation.runner.EpisodeRunner.run` (the harness's own episode: world, safety filter,
controller, `SimulatedUser`, `run_session`) with a session log. Simulated users do not learn, so
their practice changes nothing; it is run and logged all the same, so the pipeline is the one a
lab's study goes through. Everything they leave is marked simulated (`study.json`, each
participant, each log header, each questionnaire's `answered_by`, the report).

Questionnaire rule. A simulated participant answers from the measured effort of that condition's
scored trials (means over the trials; `study.measures`):

    f  = failure fraction                         (1 - success rate)
    t  = time_s / trial_s                         (share of the time limit used)
    j  = J / (J + JERK_HALF), J = input jerk      (JERK_HALF = 250 deflection/s^3: j = 0.5 there)
    a  = A / (A + ACTIONS_HALF), A = corrections + mode switches per trial (ACTIONS_HALF = 5)

    NASA-TLX (0..100, rounded to the scale's steps of 5):
        mental = 100 (a + t) / 2       physical = 100 j          temporal = 100 t
        performance = 100 f            effort = 100 (j + a + t) / 3
        frustration = 100 (f / 2 + a / 4 + j / 4)
    load L = the mean of the six / 100 (computed from the unrounded values)
    7-point items, 1 + 6 g rounded to a whole number, with the goodness g:
        ease = 1 - (j + a + t) / 3     intuitiveness = 1 - (a + t) / 2
        control = 1 - (f + j) / 2      preference = 1 - (f + L) / 2
    custom items: likert7 1 + 6 (1 - L), tlx 100 L, text "".

The rule is deterministic: the same trials give the same answers.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np

from lilac_robot.errors import UserInputError
from lilac_robot.methods import MODEL_METHODS
from lilac_robot.evaluation.plan import EpisodeSpec
from lilac_robot.study.conduct import EpisodeOrder, conduct_participant
from lilac_robot.study.measures import EpisodeMeasures
from lilac_robot.study.protocol import StudyProtocol
from lilac_robot.study.questionnaire import Item
from lilac_robot.study.record import StudyFolder
from lilac_robot.study.schedule import Step

JERK_HALF: Final[float] = 250.0
ACTIONS_HALF: Final[float] = 5.0
SIMULATED_ID_PREFIX: Final[str] = "sim-"


def simulated_id(index: int) -> str:
    """The id of simulated participant `index` (0-based): sim-01, sim-02, ..."""
    return f"{SIMULATED_ID_PREFIX}{index + 1:02d}"


def effort_features(trials: Sequence[dict[str, Any]], trial_s: float) -> dict[str, float]:
    """(f, t, j, a) of the module docstring from trial records."""
    if not trials:
        raise ValueError("a simulated participant answers only after at least one trial")
    measures = [t["measures"] for t in trials]
    jerk = float(np.mean([m["input_jerk"] for m in measures]))
    actions = float(np.mean([m["corrections"] + m["mode_switches"] for m in measures]))
    return {
        "f": 1.0 - float(np.mean([bool(t["success"]) for t in trials])),
        "t": min(1.0, float(np.mean([m["time_s"] for m in measures])) / trial_s),
        "j": jerk / (jerk + JERK_HALF),
        "a": actions / (actions + ACTIONS_HALF),
    }


def _likert(goodness: float) -> int:
    return int(round(1.0 + 6.0 * min(1.0, max(0.0, goodness))))


def simulated_answers(items: Sequence[Item], trials: Sequence[dict[str, Any]], trial_s: float) -> dict[str, Any]:
    """The answers of the module docstring's rule for `items`, from the condition's trial records."""
    x = effort_features(trials, trial_s)
    f, t, j, a = x["f"], x["t"], x["j"], x["a"]
    tlx = {
        "tlx-mental": 100 * (a + t) / 2, "tlx-physical": 100 * j, "tlx-temporal": 100 * t, "tlx-performance": 100 * f,
        "tlx-effort": 100 * (j + a + t) / 3, "tlx-frustration": 100 * (f / 2 + a / 4 + j / 4),
    }  # fmt: skip
    load = sum(tlx.values()) / len(tlx) / 100
    goodness = {"ease": 1 - (j + a + t) / 3, "intuitiveness": 1 - (a + t) / 2, "control": 1 - (f + j) / 2, "preference": 1 - (f + load) / 2}
    answers: dict[str, Any] = {}
    for item in items:
        if item.key in tlx:
            answers[item.key] = tlx[item.key]
        elif item.key in goodness:
            answers[item.key] = _likert(goodness[item.key])
        elif item.scale == "likert7":
            answers[item.key] = _likert(1 - load)
        elif item.scale == "tlx":
            answers[item.key] = 100 * load
        else:
            answers[item.key] = ""
    return answers


class SimulatedConductor:
    """A `study.conduct.Conductor` whose participants are simulated users (module docstring)."""

    simulated = True

    def __init__(self, protocol: StudyProtocol, run: Path | None, users: str, vocabulary_path: Path | None = None) -> None:
        from lilac_robot.evaluation.runner import EpisodeRunner
        from lilac_robot.teleop.factory import resolve_run
        from lilac_robot.users.vocabulary import load_vocabulary, require_ambiguous

        self.protocol, self.users = protocol, users
        vocabulary = load_vocabulary(vocabulary_path)
        if "ambiguous" in protocol.scenes:
            require_ambiguous(vocabulary, protocol.tasks, vocabulary_path)
        self.run_dirs = {method: resolve_run(run, method) for method in protocol.conditions if method in MODEL_METHODS}
        self.runner = EpisodeRunner(self.run_dirs, vocabulary, protocol.control_rate_hz)
        for method in protocol.conditions:
            self.runner.controller(method)  # every model loads (and is validated) before the first episode

    def announce(self, step: Step, participant: Any) -> None:
        """Nothing to show: a simulated participant starts every step at once."""

    def practice_ended(self) -> bool:
        """Simulated practice always runs its full time."""
        return False

    def score(self, step: Step, measures: EpisodeMeasures) -> bool | None:
        """The task's own verdict scores a simulated trial."""
        return None

    def answer(self, step: Step, items: Sequence[Item], trials: Sequence[dict[str, Any]]) -> dict[str, Any]:
        """The module docstring's rule."""
        return simulated_answers(items, trials, self.protocol.trial_s)

    def header(self, order: EpisodeOrder, spec: EpisodeSpec) -> dict[str, Any]:
        """The session log's header: what `lilac replay` needs (as `lilac teleop` writes it), the
        scene condition, the simulated user, and the study's fields."""
        from lilac_robot.control.endeff import DEFAULT_ANGULAR_SPEED_RADPS, DEFAULT_LINEAR_SPEED_MPS
        from lilac_robot.robot.safety_limits import SafetyLimits
        from lilac_robot.teleop.live import LiveSession, SessionOptions

        options = SessionOptions(
            controller=order.method, run=self.run_dirs.get(order.method), robot="sim", host=None,
            input_device=f"simulated:{order.participant.profile}", gamepad_config=None, task=order.task, seed=order.seed,
            control_rate_hz=self.protocol.control_rate_hz, linear_speed_mps=DEFAULT_LINEAR_SPEED_MPS,
            angular_speed_radps=DEFAULT_ANGULAR_SPEED_RADPS, log_path=order.log_path,
        )  # fmt: skip
        return LiveSession(options).header(SafetyLimits()) | {"condition": spec.world_condition, "label": order.name} | order.header

    def run_episode(self, order: EpisodeOrder) -> None:
        """`EpisodeRunner.run` with the session log at `order.log_path`."""
        from lilac_robot.teleop.log import SessionLogWriter

        spec = EpisodeSpec(order.method, order.task, order.scene, self.users, order.participant.index, order.seed)
        log = SessionLogWriter(order.log_path, self.header(order, spec))
        try:
            self.runner.run(spec, log=log, time_limit_s=order.time_limit_s)
        finally:
            log.close()


def simulate_study(
    study: StudyFolder, conductor: SimulatedConductor, participants: int, on_step: Callable[[Step], None] | None = None
) -> None:
    """Enrol simulated participants sim-01 .. sim-<participants> (those not yet enrolled) and run every
    unfinished step of each, in order."""
    from lilac_robot.users.profiles import profile_for_episode

    if not study.simulated:
        raise UserInputError(f"{study.path} is a study of people; simulate into a folder of its own")
    for index in range(participants):
        participant = study.enrol(simulated_id(index), lambda i: profile_for_episode(conductor.users, i).name)
        conduct_participant(conductor, participant, on_step)
