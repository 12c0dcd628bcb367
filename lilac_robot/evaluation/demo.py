"""`lilac demo`: from nothing to one narrated LILAC episode with a correction, in a few minutes.

1. Dataset: a small generated one (3 expert demonstrations per task plus 8 of each
   correction) cached in `demo_cache_dir()/data`, reused when it is already there.
2. Model: LILAC trained on it (`DEMO_EPOCHS` epochs), cached in `demo_cache_dir()/run-lilac`.
3. Episode: the oracle simulated user drives LILAC on `pick-banana` through the real session loop.
   The user only corrects when the control space cannot take it where it wants, so the demo
   looks for an episode that shows a correction: it tries nominal and then `shifted` scenes
   (objects outside the training ranges), seed by seed, and keeps the first episode with a
   correction that also succeeds, else the first with a correction, among `MAX_ATTEMPTS` tries.
   If none shows a correction it says so and keeps the first one.
4. Output folder: `demo.mp4` (1280 x 720: the scene from a camera that keeps the gripper, the
   carried object and its target in view (`teleop.display.FollowCamera`), the control-space
   arrows and the language status), `trajectory.png` (the TCP path, dashed while the correction is in force),
   `episode.json` (the `EpisodeRecord`).

The cache lives in `$LILAC_CACHE_DIR/demo`, else `$XDG_CACHE_HOME/lilac-robot/demo`, else
`~/.cache/lilac-robot/demo`. Delete it to start from scratch. An interrupted dataset there is
resumed and an unfinished run retrained; nothing the demo cannot prove it wrote is deleted, so a
damaged cache stops the demo with one sentence saying what to delete.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lilac_robot.errors import UserInputError
from lilac_robot.evaluation.plan import EpisodeSpec
from lilac_robot.evaluation.records import EpisodeRecord

DEMO_TASK = "pick-banana"
MAX_ATTEMPTS = 6
ATTEMPT_ORDER: tuple[tuple[str, int], ...] = tuple((c, s) for c in ("nominal", "shifted") for s in range(MAX_ATTEMPTS // 2))
DEMO_DEMOS_PER_TASK = 3
DEMO_CORRECTIONS_PER_INTENT = 8
DEMO_EPOCHS = 40
FRAME_SIZE = (1280, 720)  # video width, height in pixels
DEMO_KIND = "demo output"
DEMO_FILES: tuple[str, ...] = ("demo.mp4", "trajectory.png", "episode.json")


def demo_cache_dir() -> Path:
    """Where the demo keeps its dataset and model (see the module docstring)."""
    if os.environ.get("LILAC_CACHE_DIR"):
        return Path(os.environ["LILAC_CACHE_DIR"]) / "demo"
    base = Path(os.environ["XDG_CACHE_HOME"]) if os.environ.get("XDG_CACHE_HOME") else Path.home() / ".cache"
    return base / "lilac-robot" / "demo"


def ensure_dataset(
    cache: Path,
    say: Callable[[str], None],
    demos_per_task: int = DEMO_DEMOS_PER_TASK,
    corrections_per_intent: int = DEMO_CORRECTIONS_PER_INTENT,
) -> Path:
    """The cached demo dataset: generated first if missing, completed if an earlier demo was interrupted."""
    from lilac_robot.data.dataset import is_complete, read_episodes, read_manifest
    from lilac_robot.data.generate import generate_dataset, resume_dataset
    from lilac_robot.data.generation_plan import GenerationPlan

    data = cache / "data"
    workers = min(2, os.cpu_count() or 1)
    if data.exists():
        try:
            if not is_complete(read_manifest(data)):
                say(f"completing the cached dataset {data}, which an earlier run left unfinished")
                resume_dataset(data, workers=workers)
            episodes = read_episodes(data)
        except UserInputError as error:
            raise UserInputError(f"the cached demo dataset is unusable ({error}); delete {data} and run lilac demo again") from None
        say(f"reusing the cached dataset {data} ({len(episodes)} episodes)")
        return data
    say(
        f"generating a small dataset: {demos_per_task} expert demonstrations per task and "
        f"{corrections_per_intent} of each correction -> {data}"
    )
    plan = GenerationPlan(demos_per_task=demos_per_task, corrections_per_intent=corrections_per_intent)
    generate_dataset(plan, data, workers=workers)
    return data


def ensure_run(cache: Path, data: Path, say: Callable[[str], None], epochs: int = DEMO_EPOCHS) -> Path:
    """The cached LILAC run trained on `data`, trained first if it is missing or unfinished."""
    from lilac_robot.models.runs import require_finished

    run = cache / "run-lilac"
    if run.exists():
        try:
            status = require_finished(run)["status"]
        except UserInputError:
            status = "unfinished"
        if status == "complete":
            say(f"reusing the cached LILAC model {run}")
            return run
        say(f"the cached LILAC model {run} is {status}; training it again")
    from lilac_robot.data.dataset import read_episodes
    from lilac_robot.models.training import TrainConfig, train

    say(f"training LILAC on it ({epochs} epochs) -> {run}")
    metrics = train(
        read_episodes(data),
        TrainConfig(model="lilac", epochs=epochs, threads=min(2, os.cpu_count() or 1)),
        run,
        dataset_name=str(data),
        replace=True,
        inputs=[data],
    )
    say(f"trained in {metrics['train_seconds']:.0f} s: validation loss {metrics['initial_val_loss']:.4f} -> {metrics['best_val_loss']:.4f}")
    return run


@dataclass
class DemoEpisode:
    """An episode the demo ran: its record, rendered frames and narration lines."""

    record: EpisodeRecord
    frames: list[np.ndarray] = field(default_factory=list)
    narration: list[str] = field(default_factory=list)


def run_narrated_episode(runner, spec: EpisodeSpec, render: bool = True) -> DemoEpisode:
    """Run `spec` with `runner` (an `EpisodeRunner`), keeping video frames and a plain-words story.

    The story merges what the user did (`SimulatedUser.events`) with what the controller made of
    it (`Controller.status()`: the exemplar an utterance was matched to, its gate value alpha).
    """
    controller = runner.controller(spec.method)
    frames: list[np.ndarray] = []
    narration: list[str] = []
    state: dict[str, Any] = {"renderer": None, "events": 0, "status": None}

    def on_step(info, user, world) -> None:
        time_s = info.observation.time_s
        for event_time, text in user.events[state["events"] :]:
            narration.append(f"{event_time:5.1f} s  the user {text}")
        state["events"] = len(user.events)
        status = controller.status()
        if status != state["status"]:
            narration.extend(f"{time_s:5.1f} s  {line}" for line in describe_status_change(state["status"], status))
            state["status"] = status
        if render:
            if state["renderer"] is None:
                from lilac_robot.teleop.display import FollowCamera, OverlayRenderer

                state["camera"] = FollowCamera()
                state["renderer"] = OverlayRenderer(
                    world.model, world.data, width=FRAME_SIZE[0], height=FRAME_SIZE[1], camera=state["camera"].camera
                )
            observation = info.next_observation
            state["camera"].aim(framed_points(spec.task, observation))
            space = controller.control_space(observation)
            frames.append(state["renderer"].render(np.asarray(observation.ee_position_base), space, status))

    try:
        record = runner.run(spec, on_step=on_step)
    finally:
        if state["renderer"] is not None:
            state["renderer"].close()
    outcome = "succeeded" if record.success else f"failed ({record.failure_cause})"
    narration.append(f"{record.time_s:5.1f} s  the task {outcome}: {record.corrections} correction(s), path {record.path_length_m:.2f} m")
    return DemoEpisode(record, frames, narration)


def framed_points(task: str, observation) -> np.ndarray:
    """(K, 3) base-frame points the demo camera keeps in view: the TCP, the task's carried object
    and the other objects it involves (its target)."""
    from lilac_robot.world.tasks import TASK_SPECS

    spec = TASK_SPECS[task]
    names = [spec.carried] + [name for name in spec.involved if name != spec.carried]
    positions = observation.object_positions_base
    return np.array([observation.ee_position_base] + [positions[name] for name in names if name in positions], dtype=float)


def describe_status_change(before, after) -> list[str]:
    """Plain-words lines for what changed in the controller's status."""
    lines = []
    if after.message and (before is None or after.message != before.message) and "not understood" in after.message:
        lines.append(f"LILAC did not understand that: {after.message}")
    correction_ended = before is not None and before.correction is not None and after.correction is None
    exemplar_changed = before is None or after.exemplar != before.exemplar or after.correction != before.correction
    if after.exemplar is not None and exemplar_changed and not correction_ended:
        role = "a correction" if after.correction is not None else "the instruction"
        kind = {1.0: "needs the scene (alpha 1)", 0.5: "half grounded (alpha 0.5)", 0.0: "needs no scene context (alpha 0)"}
        alpha = kind.get(after.alpha, f"alpha {after.alpha}")
        lines.append(f'LILAC took it as {role}, closest training phrase "{after.exemplar}", {alpha}')
    if correction_ended:
        lines.append("LILAC dropped back to the instruction's control space")
    return lines


def choose_demo_episode(runner, say: Callable[[str], None], attempts=ATTEMPT_ORDER, render: bool = True) -> DemoEpisode:
    """The first attempted episode with a correction, preferring a successful one (module docstring).

    Attempts run without rendering; the chosen one is run again (episodes are deterministic) with
    video frames, since offscreen rendering costs more than the physics.
    """
    chosen: DemoEpisode | None = None
    for index, (condition, seed) in enumerate(attempts):
        spec = EpisodeSpec("lilac", DEMO_TASK, condition, "oracle", seed, seed)
        episode = run_narrated_episode(runner, spec, render=False)
        record = episode.record
        say(
            f"attempt {index + 1}: {condition} scene, seed {seed}: "
            f"{'success' if record.success else record.failure_cause}, {record.corrections} correction(s)"
        )
        if chosen is None or (record.corrections > 0 and chosen.record.corrections == 0):
            chosen = episode
        if record.corrections > 0 and record.success:
            chosen = episode
            break
    assert chosen is not None
    if chosen.record.corrections == 0:
        say("no attempted episode needed a correction: LILAC's first control space was good enough each time")
    if not render:
        return chosen
    record = chosen.record
    say(f"rendering the chosen episode ({record.condition} scene, seed {record.seed}) to video")
    return run_narrated_episode(runner, EpisodeSpec("lilac", DEMO_TASK, record.condition, "oracle", record.seed, record.seed), render=True)


def write_demo_outputs(directory: Path, episode: DemoEpisode) -> list[str]:
    """demo.mp4, trajectory.png and episode.json into `directory`; returns the file names."""
    from lilac_robot.evaluation.figures import plot_trajectories
    from lilac_robot.io import write_json_atomic
    from lilac_robot.world.render import write_mp4

    names = []
    if episode.frames:
        write_mp4(episode.frames, directory / "demo.mp4")
        names.append("demo.mp4")
    record = episode.record
    plot_trajectories(
        [record],
        directory / "trajectory.png",
        f"LILAC on {record.task} ({record.condition}, seed {record.seed}): dashed = correction in force",
    )
    write_json_atomic(directory / "episode.json", record.to_json() | {"narration": episode.narration})
    return names + ["trajectory.png", "episode.json"]
