# Exercised by tests/test_console_parts.py
"""The console page: viser GUI panels around the live scene, wired to `console.episodes.Episodes`.

Right (the main panel), for the person at the stick:
  * Say: an utterance box (Enter or the button submits) and what the system understood after
    every utterance: the exemplar, the intent, alpha, the similarity, or why it was rejected;
  * Teach: after an utterance, the three closest intents as buttons, the list of every intent,
    and undo (`language.teaching`);
  * Drive: the on-page pad, and buttons for gripper, correction, end correction, mode and stop
    (keys and a gamepad drive the same stick, `client.js`);
  * Status: the episode, the robot time, the stick, the control space in force.
Left (the proctor panel): task, scene condition, method and seed; start, stop and reset of an
episode; each episode's outcome and time; the session log as it streams, and its download.

`show_questionnaire` puts a form on the page as a modal (a study's questionnaire pages).
`#lilac-stamp` carries the wall time (ms since the epoch) at which the observation of the step
shown was read, and its step number, so a browser can time observation to pixels
(`lilac bench console`).
"""

from __future__ import annotations

import base64
import functools
import json
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Final

import numpy as np

from lilac_robot.console.episodes import EpisodeOutcome, EpisodeRequest, Episodes
from lilac_robot.console.parse_view import describe_parse, teach_candidates
from lilac_robot.console.scene_view import SceneView
from lilac_robot.errors import UserInputError
from lilac_robot.intents import INTENT_IDS, STOP_INTENT, TASK_IDS
from lilac_robot.teleop.input import BUTTONS
from lilac_robot.teleop.session import StepInfo
from lilac_robot.world.layout import CONDITIONS

CHANNEL_LABEL: Final[str] = "lilac-channel"
LOG_LINES_SHOWN: Final[int] = 12
BUTTON_LABELS: Final[dict[str, str]] = {
    "gripper_toggle": "Gripper", "new_correction": "Correction", "end_correction": "End correction", "cycle_mode": "Mode",
    "stop": "Stop",
}  # fmt: skip
PAD_PIXELS: Final[int] = 180


@dataclass(frozen=True)
class QuestionField:
    """One item of a questionnaire: a choice among `options`, a slider over [low, high] with
    `step`, or free text (`kind` "choice" | "slider" | "text"); `key` names it in the answers,
    `prompt` (markdown) is shown above it. A `required` choice must be clicked and a required
    slider moved before the form submits, so an item left alone never reads as an answer."""

    key: str
    label: str
    kind: str = "choice"
    options: tuple[str, ...] = ()
    low: float = 0.0
    high: float = 100.0
    step: float = 1.0
    prompt: str = ""
    required: bool = True


def client_script_loader() -> str:
    """HTML that runs `client.js` once when it is put on the page (viser renders HTML without
    running <script> tags; an image's error handler runs, and the script guards a second run)."""
    script = resources.files("lilac_robot.console").joinpath("client.js").read_text(encoding="utf-8")
    encoded = base64.b64encode(script.encode("utf-8")).decode("ascii")
    return f'<img alt="" src="data:," style="display:none" onerror="if(!window.lilacConsole){{(new Function(atob(\'{encoded}\')))()}}">'


class ConsolePage:
    """Builds the page on `server` and keeps it in step with `episodes` (module docstring)."""

    def __init__(self, server, episodes: Episodes, scene: SceneView, *, methods: tuple[str, ...], task: str, title: str) -> None:  # noqa: ANN001
        self.server = server
        self.episodes = episodes
        self.scene = scene
        self.methods = methods
        self._last_parse: Any = None
        self._log_lines: deque[str] = deque(maxlen=LOG_LINES_SHOWN)
        self._last_log_path: Path | None = None
        self._free_episodes = True
        gui = server.gui
        gui.configure_theme(control_width="large", dark_mode=False, show_logo=False)
        gui.set_panel_label("lilac console")
        gui.add_markdown(f"**lilac console**: {title}")
        with gui.add_folder("Say"):
            self.utterance = gui.add_text("utterance", "", hint="Type an instruction or a correction, then Enter")
            gui.add_button("Say")  # client.js sends its clicks, and Enter in the box, with the text
            self.understood = gui.add_markdown(describe_parse(None))
        with gui.add_folder("Teach"):
            self.teach_help = gui.add_markdown("*After an utterance, pick what you meant to teach it.*")
            self.teach_buttons = [gui.add_button(f"meant {i + 1}", visible=False) for i in range(3)]
            self.meant = gui.add_dropdown("meant intent", tuple(i for i in INTENT_IDS))
            self.teach_button = gui.add_button("Teach as the chosen intent", disabled=True)
            self.undo_button = gui.add_button("Undo teaching")
            self.teach_result = gui.add_markdown("")
        with gui.add_folder("Drive"):
            buttons = json.dumps({label: name for name, label in BUTTON_LABELS.items()})
            gui.add_html(
                f'<canvas id="lilac-pad" width="{PAD_PIXELS}" height="{PAD_PIXELS}" data-buttons=\'{buttons}\' '
                'style="touch-action:none;display:block;margin:auto"></canvas>' + client_script_loader()
            )
            for name, label in BUTTON_LABELS.items():  # client.js sends their clicks as presses
                gui.add_button(label, color="red" if name == "stop" else None)
            self.channel = gui.add_text(CHANNEL_LABEL, "")
        with gui.add_folder("Status"):
            self.status = gui.add_markdown("*No episode yet.*")
            self.stamp = gui.add_html('<span id="lilac-stamp" data-observation-ms="0" data-step="-1"></span>')
        proctor = gui.add_panel()
        with proctor.add_tab("Proctor"):
            self.task = gui.add_dropdown("task", TASK_IDS, initial_value=task)
            self.condition = gui.add_dropdown("condition", CONDITIONS)
            self.method = gui.add_dropdown("method", methods, initial_value=methods[0])
            self.seed = gui.add_number("seed", 0, min=0, step=1)
            self.time_limit = gui.add_number("time limit (s, 0: the task's)", 0.0, min=0.0, step=1.0)
            self.start_button = gui.add_button("Start episode", color="green")
            self.end_button = gui.add_button("Stop episode", disabled=True)
            self.reset_button = gui.add_button("Reset scene")
            self.proctor_note = gui.add_markdown("")
            self.table = gui.add_markdown("*No episodes yet.*")
            self.log_view = gui.add_markdown("")
            self.download = gui.add_button("Download session log", disabled=True)
        proctor.dock_left()
        self._presses_seen: dict[str, int] = {}
        self._said_seen = 0
        self._wire()
        episodes.on("step", self._on_step)
        episodes.on("parse", self._on_parse)
        episodes.on("episode_start", self._on_episode_start)
        episodes.on("episode_end", self._on_episode_end)
        episodes.on("index", self._on_index)
        server.on_client_disconnect(lambda client: self._on_disconnect())

    # -- page -> console --------------------------------------------------------------------------
    def _wire(self) -> None:
        self.channel.on_update(lambda event: self._on_channel(self.channel.value))
        for button in self.teach_buttons:
            button.on_click(lambda event, button=button: self._teach(button.label.removeprefix("meant: ")))
        self.teach_button.on_click(lambda event: self._teach(self.meant.value))
        self.undo_button.on_click(lambda event: self._undo())
        self.start_button.on_click(lambda event: self._start())
        self.end_button.on_click(lambda event: self.episodes.stop())
        self.reset_button.on_click(lambda event: self._reset())
        self.download.on_click(lambda event: self._download(event.client))

    def _on_channel(self, value: str) -> None:
        """The browser's stick, cumulative button counts and utterances (`client.js`): the
        presses and utterances counted past those already taken are new."""
        try:
            message = json.loads(value)
            x, y = (float(v) for v in message["z"])
            presses = {str(k): int(v) for k, v in message.get("presses", {}).items()}
            said = message.get("said", {"count": 0, "recent": []})
            said_count, recent = int(said["count"]), [str(text) for text in said["recent"]]
        except (ValueError, TypeError, KeyError):
            return  # not from client.js: ignore rather than move
        self.episodes.device.set_stick(x, y)
        for name, count in presses.items():
            if name in BUTTONS:
                for _ in range(max(0, count - self._presses_seen.get(name, 0))):
                    self.episodes.device.press(name)
                self._presses_seen[name] = max(count, self._presses_seen.get(name, 0))
        new = min(max(0, said_count - self._said_seen), len(recent))
        self._said_seen = max(said_count, self._said_seen)
        for text in recent[len(recent) - new :]:
            self._say(text)

    def _on_disconnect(self) -> None:
        self.episodes.device.release_stick()
        self._presses_seen.clear()
        self._said_seen = 0

    def _say(self, text: str) -> None:
        if not text.strip():
            self.episodes.console.cancel_prompt()
            return
        try:
            self.episodes.say(text, self.method.value)
        except UserInputError as error:
            self.understood.content = f"**{error}**"

    def _teach(self, intent: str) -> None:
        parse = self._last_parse
        if parse is None:
            return
        try:
            change = self.episodes.teach(parse.utterance, intent, self.method.value)
        except UserInputError as error:
            self.teach_result.content = f"**Not taught:** {error}"
            return
        self.teach_result.content = (f"**Taught** *{change.phrase}* as **{change.intent}** (it stands for *{change.stands_for}*); "
                                     f"index version {change.version}. Say it again.")  # fmt: skip

    def _undo(self) -> None:
        try:
            change = self.episodes.undo_teaching(self.method.value)
        except UserInputError as error:
            self.teach_result.content = f"**Nothing undone:** {error}"
            return
        self.teach_result.content = f"**Undone**: back to index version {change.version}."

    def request(self) -> EpisodeRequest:
        """The episode the proctor panel describes now."""
        limit = float(self.time_limit.value)
        return EpisodeRequest(self.task.value, self.method.value, self.condition.value, int(self.seed.value), limit if limit > 0 else None)

    def _start(self) -> None:
        if not self._free_episodes:
            return
        try:
            path = self.episodes.start(self.request())
        except UserInputError as error:
            self.proctor_note.content = f"**Not started:** {error}"
            return
        self.proctor_note.content = f"Episode running; log `{path}`."

    def _reset(self) -> None:
        if not self._free_episodes:
            return
        self.episodes.stop("the proctor reset the scene")
        self.episodes.wait(5.0)
        try:
            self.episodes.show_scene(self.task.value, self.condition.value, int(self.seed.value))
        except UserInputError as error:
            self.proctor_note.content = f"**Not reset:** {error}"
            return
        self.show_idle()
        self.proctor_note.content = f"Scene reset: {self.task.value}, {self.condition.value}, seed {int(self.seed.value)}."

    def _download(self, client: Any) -> None:
        path = self._last_log_path
        if path is None or not path.is_file() or client is None:
            return
        client.send_file_download(path.name, path.read_bytes(), save_immediately=True)

    # -- console -> page --------------------------------------------------------------------------
    def show_idle(self) -> None:
        """Show the scene between episodes (the laid-out world, or the real arm as it stands)."""
        world = self.episodes.world
        if world is not None:
            self.scene.show_world(world.data)
        else:
            observation = self.episodes.observe()
            if observation is not None:
                self.scene.show_joints(observation.joint_positions, observation.gripper_width)

    def _on_step(self, info: StepInfo, controller: Any) -> None:
        observed_ms = time.time() * 1e3
        observation = info.next_observation
        world = self.episodes.world
        if world is not None:
            self.scene.show_world(world.data)
        else:
            self.scene.show_joints(observation.joint_positions, observation.gripper_width)
        space = controller.control_space(observation)
        self.scene.show_control_space(space, observation.ee_position_base)
        status = controller.status()
        request = self.episodes.current
        z = info.user_input.z
        lines = [
            f"**{request.task if request else ''}** with **{controller.name}** ({request.condition if request else ''}, seed {request.seed if request else ''})",
            f"time {observation.time_s:.1f} s, step {info.step}; stick ({z[0]:+.2f}, {z[1]:+.2f}); gripper {observation.gripper_width * 1e3:.0f} mm",
            f"control space: {space.label if space is not None else 'none yet'}",
        ]
        if status.exemplar is not None:
            lines.append(f"in force: *{status.exemplar}*, alpha {status.alpha:g}")
        if status.mode is not None:
            lines.append(f"mode {status.mode}")
        if status.message:
            lines.append(f"note: {status.message}")
        twist = info.command.twist_base
        self._log_lines.append(
            f"{info.step:5d} {info.observation.time_s:6.1f}s z=({z[0]:+.2f},{z[1]:+.2f}) v={np.linalg.norm(twist[:3]):.3f}m/s"
            + (f' "{info.user_input.utterance}"' if info.user_input.utterance else "")
            + (" gripper" if info.user_input.gripper_toggle else "")
        )
        with self.server.atomic():
            self.status.content = "\n\n".join(lines)
            self.log_view.content = "```\n" + "\n".join(self._log_lines) + "\n```"
            self.stamp.content = f'<span id="lilac-stamp" data-observation-ms="{observed_ms:.3f}" data-step="{info.step}"></span>'
        self.server.flush()

    def _on_parse(self, parse: Any, request: EpisodeRequest | None) -> None:
        self._last_parse = parse
        self.understood.content = describe_parse(parse)
        if parse.intent == STOP_INTENT:
            for button in self.teach_buttons:
                button.visible = False
            self.teach_button.disabled = True
            self.teach_help.content = "*A stop cannot be taught.*"
            return
        intents = tuple(sorted(set(self.episodes.runtime_for(request.method if request else self.method.value).index.intents)))
        for button, intent in zip(self.teach_buttons, teach_candidates(parse, intents) + [None] * 3):
            button.visible = intent is not None
            if intent is not None:
                button.label = f"meant: {intent}"
        self.meant.options = intents
        self.teach_button.disabled = False
        verdict = "was not understood" if not parse.accepted else f"was understood as {parse.intent}"
        self.teach_help.content = f"*{parse.utterance!r} {verdict}. If you meant something else, pick it:*"

    def _on_episode_start(self, request: EpisodeRequest, log_path: Path) -> None:
        self._last_log_path = Path(log_path)
        self._log_lines.clear()
        self.start_button.disabled = True
        self.end_button.disabled = False
        self.download.disabled = False
        self.status.content = f"Episode started: {request.task} with {request.method}."

    def _on_episode_end(self, outcome: EpisodeOutcome) -> None:
        self.start_button.disabled = False
        self.end_button.disabled = True
        rows = ["| # | task | method | condition | seed | outcome | success | time (s) |", "|---|---|---|---|---|---|---|---|"]
        for number, o in enumerate(self.episodes.outcomes, start=1):
            success = "" if o.success is None else ("yes" if o.success else f"no ({o.failure_cause})")
            rows.append(
                f"| {number} | {o.request.task} | {o.request.method} | {o.request.condition} | {o.request.seed} | {o.outcome} | {success} | {o.duration_s:.1f} |"
            )
        self.table.content = "\n".join(rows)
        self.proctor_note.content = f"Episode ended: {outcome.reason}. Log `{outcome.log_path}`."
        self.status.content = f"Episode ended: {outcome.reason}."

    def _on_index(self, change: Any) -> None:
        self.undo_button.disabled = False

    # -- study pages ------------------------------------------------------------------------------
    def hide_free_episodes(self) -> None:
        """Take away the Proctor panel's Start episode and Reset scene (a study starts its own
        episodes; one started from the panel would collide with them). Stop episode stays."""
        self._free_episodes = False
        self.start_button.visible = False
        self.reset_button.visible = False

    def show_questionnaire(self, title: str, fields: list[QuestionField], on_submit: Callable[[dict[str, Any]], None]) -> Any:
        """A modal form of `fields`; Submit calls `on_submit({key: answer})` and closes it once every
        required item is answered (else it names the unanswered ones and stays). An answered item's
        label gains a check mark and, for a choice, the option picked (viser's button groups do not
        show a selection). Returns the modal handle (`close()` takes it away unanswered)."""
        gui = self.server.gui
        answered: set[str] = set()
        inputs: dict[str, Any] = {}
        with gui.add_modal(title) as modal:
            for item in fields:
                if item.prompt:
                    gui.add_markdown(item.prompt)
                if item.kind == "choice":
                    handle = (
                        gui.add_button_group(item.label, item.options)
                        if len(item.options) <= 7
                        else gui.add_dropdown(item.label, item.options)
                    )
                elif item.kind == "slider":
                    handle = gui.add_slider(item.label, item.low, item.high, item.step, item.low)
                elif item.kind == "text":
                    handle = gui.add_text(item.label, "")
                else:
                    raise ValueError(f"unknown question kind {item.kind!r}; use choice, slider or text")
                inputs[item.key] = handle
                if item.kind != "text":
                    mark = functools.partial(self._mark_answered, answered, item, handle)
                    (handle.on_click if item.kind == "choice" and len(item.options) <= 7 else handle.on_update)(mark)
            note = gui.add_markdown("")
            submit = gui.add_button("Submit", color="green")

        def submitted(event: Any) -> None:
            missing = [item.label for item in fields if item.required and item.kind != "text" and item.key not in answered]
            if missing:
                note.content = "**Please answer:** " + ", ".join(missing)
                return
            answers = {key: handle.value for key, handle in inputs.items()}
            modal.close()
            on_submit(answers)

        submit.on_click(submitted)
        return modal

    @staticmethod
    def _mark_answered(answered: set[str], item: QuestionField, handle: Any, event: Any) -> None:
        answered.add(item.key)
        handle.label = f"{item.label} ✓ {handle.value}" if item.kind == "choice" else f"{item.label} ✓"
