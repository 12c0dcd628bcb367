# Exercised by tests/test_console_browser.py, tests/integration/test_console_franka.py
"""`ConsoleApp`: the browser console as one object, for `lilac console`, tests, benchmarks and studies.

    app = ConsoleApp(ConsoleSettings(run=RUN), port=8080)      # serves http://127.0.0.1:8080
    app.start_episode(EpisodeRequest("pick-banana", "lilac"))  # a session loop with the page as input
    outcome = app.wait_episode()                               # EpisodeOutcome, its log replays
    app.close()

It owns one viser server on loopback (`host` may widen that), the page (`console.page`), the scene
(`console.scene_view`) and the episodes (`console.episodes`). Between episodes a background
thread refreshes the scene (`IDLE_REFRESH_HZ`), so a real arm moved by hand shows as it stands.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any, Final

from lilac_robot.console.episodes import ConsoleSettings, EpisodeOutcome, EpisodeRequest, Episodes
from lilac_robot.console.page import ConsolePage, QuestionField
from lilac_robot.console.page_input import PageConsole, PageDevice
from lilac_robot.console.scene_view import SceneView
from lilac_robot.errors import UserInputError
from lilac_robot.methods import MODEL_METHODS

IDLE_REFRESH_HZ: Final[float] = 5.0


def available_methods(run: Path | None) -> tuple[str, ...]:
    """The controllers a run offers, then endeff: the run's own kind when RUN holds one model,
    else each kind with a RUN/<kind> model (as `teleop.factory.resolve_run` finds them)."""
    if run is None:
        return ("endeff",)
    from lilac_robot.models.runs import CONFIG_FILE, read_config

    if (Path(run) / CONFIG_FILE).is_file():
        return (str(read_config(Path(run))["model"]["kind"]), "endeff")
    methods = tuple(name for name in MODEL_METHODS if (Path(run) / name / CONFIG_FILE).is_file())
    if not methods:
        raise UserInputError(
            f"{run} holds no trained model (no config.json in it or in a folder per controller); give the --out folder of lilac train"
        )
    return methods + ("endeff",)


class ConsoleApp:
    """The console server (see the module docstring)."""

    def __init__(
        self, settings: ConsoleSettings, *, task: str = "pick-banana", port: int = 8080, host: str = "127.0.0.1", light: bool = False
    ) -> None:
        """`light`: the arm from its collision hulls, no shadows and no environment lighting, for
        browsers that render WebGL without a GPU (`console.scene_view`)."""
        import viser

        from lilac_robot.world.scene_build import build_arm_model

        self.settings = settings
        self.methods = available_methods(settings.run)
        self.episodes = Episodes(settings, PageDevice(), PageConsole())
        for method in self.methods:
            self.episodes.controller(method)  # load every model (and the encoder) before serving
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        try:
            if settings.robot == "sim":
                self.episodes.show_scene(task, "nominal", 0)
                model = self.episodes.world.model
            else:
                model = build_arm_model()
            self.scene = SceneView(self.server, model, light=light)
            if light:
                self.server.scene.configure_default_lights(cast_shadow=False)
                self.server.scene.configure_environment_map(hdri=None)
            title = f"run `{settings.run}`, " if settings.run is not None else ""
            title += f"{settings.robot}{' at ' + settings.host if settings.host else ''}, {settings.control_rate_hz:g} Hz"
            self.page = ConsolePage(self.server, self.episodes, self.scene, methods=self.methods, task=task, title=title)
            self.page.show_idle()
        except BaseException:
            self.server.stop()
            self.episodes.close()
            raise
        self._closed = threading.Event()
        self._idle = threading.Thread(target=self._refresh_idle, name="lilac-console-idle", daemon=True)
        self._idle.start()

    @property
    def url(self) -> str:
        """Where the page is served."""
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    def _refresh_idle(self) -> None:
        while not self._closed.wait(1.0 / IDLE_REFRESH_HZ):
            if not self.episodes.running and self.settings.robot != "sim":
                self.page.show_idle()

    # -- the Python API a study protocol drives -------------------------------------------------
    def start_episode(self, request: EpisodeRequest) -> Path:
        """Start an episode of task T with condition C under method M; returns its log path."""
        return self.episodes.start(request)

    def stop_episode(self, reason: str = "the proctor stopped the episode") -> None:
        """End the running episode at its next step."""
        self.episodes.stop(reason)

    def wait_episode(self, timeout_s: float | None = None) -> EpisodeOutcome | None:
        """The outcome of the running (or last) episode once it has ended; None on timeout."""
        return self.episodes.wait(timeout_s)

    def reset_scene(self, task: str, condition: str = "nominal", seed: int = 0) -> None:
        """Lay out (or home) the scene for the next episode."""
        self.episodes.show_scene(task, condition, seed)
        self.page.show_idle()

    def show_questionnaire(self, title: str, fields: list[QuestionField], on_submit: Callable[[dict[str, Any]], None]) -> Any:
        """Show a questionnaire page; `on_submit(answers)` gets {field key: answer}."""
        return self.page.show_questionnaire(title, fields, on_submit)

    def on(self, event: str, callback: Callable[..., None]) -> None:
        """Listen to "episode_start", "step", "parse", "episode_end" or "index" (`console.episodes`)."""
        self.episodes.on(event, callback)

    def close(self) -> None:
        """Stop any episode, release the robot, stop the server; safe to call twice."""
        if self._closed.is_set():
            return
        self._closed.set()
        self.episodes.close()
        self.server.stop()
