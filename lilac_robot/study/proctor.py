# Exercised by tests/integration/test_study_franka.py
"""A study run by a proctor on the browser console (`lilac study run`): the Study panel and its conductor.

The console (`console.app.ConsoleApp`) serves the page the participant drives: scene, control
space, utterance box (the proctor types what the participant says, as in the paper), pad, buttons.
This module adds a Study panel for the proctor and implements `study.conduct.Conductor` on it:

    announce      the panel names the participant (id only), the condition (its place in the
                  order) and the step; the scene of the step is laid out; the step starts when
                  the proctor presses its Start button
    run_episode   `ConsoleApp.start_episode` with the step's task, method, scene, seed, time limit,
                  log path and the study's header fields; Stop ends it (a trial so ended is a failure
                  in simulation, "stopped-by-proctor"); during practice "End practice" ends the
                  episode and the practice
    score         on a real robot, the proctor's Success or Failure button; in simulation the task's own check
    answer        `ConsoleApp.show_questionnaire`: the items as a form the participant fills in and submits

Every wait polls a threading.Event with a short timeout, so Ctrl-C reaches the main thread at once
(never `Thread.join`, which Ctrl-C leaves believing a still-running episode has ended), and
`ConsoleApp.close` then stops the episode, whose log ends with the reason "the console was closed".
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import Any, Final

from lilac_robot.console.app import ConsoleApp
from lilac_robot.console.episodes import EpisodeRequest
from lilac_robot.console.page import QuestionField
from lilac_robot.study.conduct import EpisodeOrder
from lilac_robot.study.measures import EpisodeMeasures
from lilac_robot.study.questionnaire import LIKERT_POINTS, TLX_HIGH, TLX_LOW, TLX_STEP, Item
from lilac_robot.study.record import Participant
from lilac_robot.study.schedule import Step, practice_seed, scene_layout

POLL_S: Final[float] = 0.2


def question_field(item: Item) -> QuestionField:
    """The console form field of a questionnaire item: seven buttons, a 0-100 slider in steps of
    5, or a text box."""
    if item.scale == "likert7":
        return QuestionField(item.key, item.label, "choice", tuple(str(p) for p in LIKERT_POINTS), prompt=item.prompt)
    if item.scale == "tlx":
        return QuestionField(item.key, item.label, "slider", low=TLX_LOW, high=TLX_HIGH, step=TLX_STEP, prompt=item.prompt)
    return QuestionField(item.key, item.label, "text", prompt=item.prompt, required=False)


def describe_step(step: Step, participant: Participant) -> str:
    """One line for the proctor: what the step is."""
    protocol = participant.protocol
    where = f"condition {step.position} of {len(protocol.conditions)}: **{step.condition}**"
    if step.kind == "practice":
        return f"{where}. **Practice**, {protocol.practice_s:g} s on {step.task} (logged, not scored)."
    if step.kind == "trial":
        note = " Ask for the task with an underspecified first instruction." if step.scene == "ambiguous" else ""
        return f"{where}. **Trial** {step.number} of {step.task} ({step.scene} scene), at most {protocol.trial_s:g} s.{note}"
    return f"{where}. **Questionnaire** about {step.condition}: the participant answers on the page."


class ConsoleConductor:
    """The `Conductor` of a proctored study on the console (module docstring)."""

    simulated = False

    def __init__(self, app: ConsoleApp, participant: Participant) -> None:
        self.app = app
        self.participant = participant
        self.proctor_scores = app.settings.robot != "sim"
        self._start = threading.Event()
        self._end_practice = threading.Event()
        self._verdict: list[bool] = []
        self._verdict_given = threading.Event()
        self._answers: list[dict[str, Any]] = []
        self._answered = threading.Event()
        self._episode_ended = threading.Event()
        self._outcomes: list[Any] = []
        self._practising = False
        app.on("episode_end", self._on_episode_end)
        gui = app.server.gui
        panel = gui.add_panel()
        with panel.add_tab("Study"):
            protocol = participant.protocol
            order = " → ".join(dict.fromkeys(s.condition for s in participant.schedule))
            gui.add_markdown(f"**{protocol.name}**\n\nparticipant **{participant.id}** (#{participant.index + 1}); order {order}")
            self.step_text = gui.add_markdown("")
            self.start_button = gui.add_button("Start", color="green", disabled=True)
            self.stop_button = gui.add_button("Stop", disabled=True)
            self.end_practice_button = gui.add_button("End practice", disabled=True)
            self.success_button = gui.add_button("Success", color="green", visible=False)
            self.failure_button = gui.add_button("Failure", color="red", visible=False)
            self.note = gui.add_markdown("")
        panel.dock_left()
        self.panel = panel
        app.page.hide_free_episodes()
        self.start_button.on_click(lambda event: self._start.set())
        self.stop_button.on_click(lambda event: self.app.stop_episode("the proctor stopped the episode"))
        self.end_practice_button.on_click(lambda event: self._on_end_practice())
        self.success_button.on_click(lambda event: self._give_verdict(True))
        self.failure_button.on_click(lambda event: self._give_verdict(False))

    # -- page callbacks (viser's threads) -----------------------------------------------------------
    def _on_end_practice(self) -> None:
        self._end_practice.set()
        self.app.stop_episode("the proctor ended practice")

    def _on_episode_end(self, outcome: Any) -> None:
        self._outcomes.append(outcome)
        self._episode_ended.set()

    def _give_verdict(self, success: bool) -> None:
        self._verdict.append(success)
        self._verdict_given.set()

    @staticmethod
    def _wait(event: threading.Event) -> None:
        while not event.wait(POLL_S):
            pass
        event.clear()

    # -- the Conductor protocol ---------------------------------------------------------------------
    def announce(self, step: Step, participant: Participant) -> None:
        """Show the step, lay out its scene, and wait for the proctor's Start."""
        self.step_text.content = "**Next:** " + describe_step(step, participant)
        if step.kind != "questionnaire":
            seed = practice_seed(participant.protocol, participant.index, step.position, 1) if step.kind == "practice" else step.seed
            self.app.reset_scene(step.task, scene_layout(step.scene), seed)
        self._end_practice.clear()
        self._practising = step.kind == "practice"
        self.start_button.label = f"Start {step.kind}"
        self.start_button.disabled = False
        self._wait(self._start)
        self.start_button.disabled = True
        self.step_text.content = "**Now:** " + describe_step(step, participant)

    def run_episode(self, order: EpisodeOrder) -> None:
        """Run the episode on the console until it ends (module docstring)."""
        request = EpisodeRequest(order.task, order.method, scene_layout(order.scene), order.seed, order.time_limit_s, order.log_path,
                                 label=order.name, header=order.header)  # fmt: skip
        self._episode_ended.clear()
        self.app.start_episode(request)
        self.stop_button.disabled = False
        self.end_practice_button.disabled = not self._practising
        try:
            self._wait(
                self._episode_ended
            )  # not Thread.join: Ctrl-C inside a join marks the running episode's thread as ended (CPython 3.11)
            outcome = self._outcomes[-1]
        finally:
            self.stop_button.disabled = True
            self.end_practice_button.disabled = True
        self.note.content = f"{order.name}: {outcome.reason} ({outcome.duration_s:.1f} s)."

    def practice_ended(self) -> bool:
        """Whether the proctor pressed End practice."""
        return self._end_practice.is_set()

    def score(self, step: Step, measures: EpisodeMeasures) -> bool | None:
        """The proctor's verdict on a real robot; None (the task's check) in simulation."""
        if not self.proctor_scores:
            return None
        self.note.content = f"Trial ended after {measures.time_s:.1f} s ({measures.reason}). **Did the participant succeed?**"
        self.success_button.visible = self.failure_button.visible = True
        try:
            self._wait(self._verdict_given)
        finally:
            self.success_button.visible = self.failure_button.visible = False
        return self._verdict.pop()

    def answer(self, step: Step, items: Sequence[Item], trials: Sequence[dict[str, Any]]) -> dict[str, Any]:
        """Show the questionnaire on the page and wait for the participant's Submit."""
        self._answers.clear()
        self._answered.clear()
        title = f"About control mode {step.position} of {len(self.participant.protocol.conditions)}"
        modal = self.app.show_questionnaire(title, [question_field(item) for item in items], self._submitted)
        self.note.content = "The questionnaire is on the page."
        try:
            self._wait(self._answered)
        except BaseException:
            modal.close()
            raise
        self.note.content = "Answers saved."
        return self._answers[-1]

    def _submitted(self, answers: dict[str, Any]) -> None:
        self._answers.append(answers)
        self._answered.set()

    def finish(self) -> None:
        """Tell the proctor the participant is done."""
        self.step_text.content = f"**Participant {self.participant.id} has finished the study.** Thank you."
        self.start_button.disabled = True
