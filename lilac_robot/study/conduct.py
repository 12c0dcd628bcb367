# Exercised by tests/integration/test_study_franka.py
"""Walk one participant through the protocol, resuming at the first unfinished step.

The same walk serves people (`study.proctor.ConsoleConductor`: the browser console, a proctor at
its Study panel) and simulated participants (`study.simulate.SimulatedConductor`); a conductor
only runs what the walk asks for:

    announce(step, participant)   show what comes next; a proctor starts it from the page
    run_episode(order)            one episode on the session loop, its log at `order.log_path`
    practice_ended()              True once the proctor ended practice early
    score(step, measures)         the proctor's verdict on a real robot (None: the task's own)
    answer(step, items, trials)   the questionnaire's raw answers {key: value}

Practice: episodes on fresh scenes follow one another, each limited to the practice time left,
until the time is used (less than one control period left) or the proctor ends it; each episode
is logged and recorded (not scored), and `practice.json` closes the step. Trial: one episode with
the protocol's time limit, scored by the task's success check (simulation) or the proctor (a real
robot). Questionnaire: the answers, validated against the items, with the derived scores.

An episode whose log shows no finished ending (`measures.is_finished`: Ctrl-C, an internal error)
is not recorded: Ctrl-C raises `KeyboardInterrupt` and an error `StudyEpisodeFailed`, and the next
run of the command starts that episode again (the old log moves to `aborted/`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from lilac_robot.errors import LilacError
from lilac_robot.study.measures import EpisodeMeasures, is_finished, measure_episode
from lilac_robot.study.questionnaire import Item, coerce_answers, scores
from lilac_robot.study.record import Participant, now_iso
from lilac_robot.study.schedule import Step, practice_seed
from lilac_robot.teleop.log import read_session_log


class StudyEpisodeFailed(LilacError, RuntimeError):
    """An episode ended with an internal error; the step is left unfinished, to run again."""


@dataclass(frozen=True)
class EpisodeOrder:
    """One episode a conductor runs: `method` on `task` in scene condition `scene` from `seed`,
    for at most `time_limit_s` of robot time, logged at `log_path` with `header` added."""

    participant: Participant
    step: Step
    name: str
    task: str
    method: str
    scene: str
    seed: int
    time_limit_s: float
    log_path: Path
    header: dict[str, Any] = field(default_factory=dict)


class Conductor(Protocol):
    """What runs the episodes and asks the questions (module docstring)."""

    simulated: bool

    def announce(self, step: Step, participant: Participant) -> None: ...

    def run_episode(self, order: EpisodeOrder) -> None: ...

    def practice_ended(self) -> bool: ...

    def score(self, step: Step, measures: EpisodeMeasures) -> bool | None: ...

    def answer(self, step: Step, items: Sequence[Item], trials: Sequence[dict[str, Any]]) -> dict[str, Any]: ...


def _header(participant: Participant, step: Step, name: str, simulated: bool) -> dict[str, Any]:
    """What a study adds to every session log's header (the participant is an id only)."""
    return {"study": {"name": participant.protocol.name, "participant": participant.id, "simulated": simulated, "step": name,
                      "kind": step.kind, "condition": step.condition, "position": step.position, "scene": step.scene}}  # fmt: skip


def _episode(conductor: Conductor, participant: Participant, step: Step, name: str, seed: int, time_limit_s: float) -> EpisodeMeasures:
    """Run one episode of `step` as `name` and return its measures (module docstring for failures)."""
    log_path = participant.log_path(name)
    participant.set_aside(log_path)  # a killed run's log of this episode: kept aside, never scored
    order = EpisodeOrder(participant, step, name, step.task, step.condition, step.scene, seed, time_limit_s, log_path,
                         _header(participant, step, name, conductor.simulated))  # fmt: skip
    conductor.run_episode(order)
    log = read_session_log(log_path)
    if not is_finished(log):
        outcome = (log.end or {}).get("outcome")
        if outcome == "error" or outcome is None:
            raise StudyEpisodeFailed(
                f"the episode {name} of participant {participant.id} ended with an internal error (log {log_path}); run the command again to redo it"
            )
        raise KeyboardInterrupt
    return measure_episode(log)


def _episode_record(step: Step, name: str, seed: int, measures: EpisodeMeasures, log_path: Path) -> dict[str, Any]:
    return {"step": name, "kind": step.kind, "position": step.position, "condition": step.condition, "task": step.task,
            "scene": step.scene, "number": step.number, "seed": seed, "log": log_path.name, "measures": measures.to_json(),
            "finished_at": now_iso()}  # fmt: skip


def _practice(conductor: Conductor, participant: Participant, step: Step) -> None:
    protocol = participant.protocol
    period_s = 1.0 / protocol.control_rate_hz
    episodes: list[str] = []
    used_s = 0.0
    number = 1
    while participant.record_path(f"{step.folder}/practice-{number}").is_file():  # resuming: episodes already practised
        name = f"{step.folder}/practice-{number}"
        used_s += max(period_s, float(participant.read(name)["measures"]["time_s"]))
        episodes.append(name)
        number += 1
    ended_by = "time"
    while protocol.practice_s - used_s >= period_s:
        if conductor.practice_ended():
            ended_by = "proctor"
            break
        name = f"{step.folder}/practice-{number}"
        seed = practice_seed(protocol, participant.index, step.position, number)
        measures = _episode(conductor, participant, step, name, seed, protocol.practice_s - used_s)
        participant.write(name, _episode_record(step, name, seed, measures, participant.log_path(name)))
        used_s += max(period_s, measures.time_s)  # an episode stopped at once still uses a period: the loop ends
        episodes.append(name)
        number += 1
    participant.write(step.name, {"step": step.name, "kind": "practice", "position": step.position, "condition": step.condition,
                                  "episodes": episodes, "practice_s": used_s, "ended_by": ended_by, "finished_at": now_iso()})  # fmt: skip


def _trial(conductor: Conductor, participant: Participant, step: Step) -> None:
    measures = _episode(conductor, participant, step, step.name, step.seed, participant.protocol.trial_s)
    verdict = conductor.score(step, measures)
    if verdict is None and measures.task_success is None:
        raise RuntimeError(f"trial {step.name} has neither the task's verdict nor the proctor's")
    success = bool(measures.task_success if verdict is None else verdict)
    record = _episode_record(step, step.name, step.seed, measures, participant.log_path(step.name))
    record |= {"success": success, "failure_cause": measures.failure_cause(success), "scored_by": "task" if verdict is None else "proctor"}
    participant.write(step.name, record)


def condition_trials(participant: Participant, step: Step) -> list[dict[str, Any]]:
    """The records of the scored trials of `step`'s condition (finished so far)."""
    return [participant.read(s.name) for s in participant.schedule
            if s.kind == "trial" and s.position == step.position and participant.done(s)]  # fmt: skip


def _questionnaire(conductor: Conductor, participant: Participant, step: Step) -> None:
    items = participant.protocol.questionnaire
    answers = coerce_answers(items, conductor.answer(step, items, condition_trials(participant, step)))
    participant.write(step.name, {
        "step": step.name, "kind": "questionnaire", "position": step.position, "condition": step.condition, "answers": answers,
        "scores": scores(answers), "answered_by": "simulated rule" if conductor.simulated else "participant", "finished_at": now_iso(),
    })  # fmt: skip


STEP_RUNNERS: dict[str, Callable[[Conductor, Participant, Step], None]] = {
    "practice": _practice,
    "trial": _trial,
    "questionnaire": _questionnaire,
}


def conduct_participant(conductor: Conductor, participant: Participant, on_step: Callable[[Step], None] | None = None) -> int:
    """Run every unfinished step of `participant` in order; returns how many steps ran.
    `on_step(step)` is called after each (progress bars)."""
    ran = 0
    for step in participant.schedule:
        if participant.done(step):
            continue
        conductor.announce(step, participant)
        STEP_RUNNERS[step.kind](conductor, participant, step)
        ran += 1
        if on_step is not None:
            on_step(step)
    return ran
