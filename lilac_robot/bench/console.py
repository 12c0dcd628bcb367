# Exercised by tests/test_cli_bench.py
"""`lilac bench console`: teaching latency, and the console page's update latency in a real browser.

Teaching (`teach_*`): a small LILAC run (the default architecture trained one epoch on synthetic
episodes; the index has its ~100 exemplars) is taught N phrases (10, or 3 with --quick), each first
rejected. From the pick (`Episodes.teach`, as the page's button calls it, no episode running) to
the next use (the same phrase parsed again, accepted): the warm-started refit of the intent
classifier, the atomic save of the new index version, and putting it in force.

Page (`page_*`): the console serves the page to headless Chromium (Debian's, software WebGL, no
GPU; the `light` scene) and runs an end-effector episode of S steps (100, or 30 with --quick) at
10 Hz with the stick held. For each step the server stamps the wall time (ms since the epoch) at
which the step's observation was handed to the page (`#lilac-stamp`, written with the scene and
status updates of that step); in the browser a MutationObserver sees the stamp arrive, and the
time after the next frame is produced (requestAnimationFrame, then a task queued from it: the
frame with the change has been painted) is the pixel time. Latency = pixel time - stamp, both
`Date`-epoch clocks of this machine. Steps whose stamp was replaced before a frame showed it
are counted as `page_steps_not_shown`.

The machine may be shared: load averages before and after are recorded.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

OBSERVER = """
window.__lilacStamps = [];
new MutationObserver(() => {
  const stamp = document.getElementById("lilac-stamp");
  if (!stamp || stamp.dataset.step === window.__lilacLastStep) return;
  window.__lilacLastStep = stamp.dataset.step;
  const entry = {step: Number(stamp.dataset.step), observation_ms: Number(stamp.dataset.observationMs),
                 dom_ms: performance.timeOrigin + performance.now()};
  requestAnimationFrame(() => setTimeout(() => {
    entry.pixels_ms = performance.timeOrigin + performance.now();
    window.__lilacStamps.push(entry);
  }, 0));
}).observe(document, {subtree: true, childList: true, attributes: true});
"""
# Phrasings naming "left" that the small run rejects; each is taught only if still rejected when
# its turn comes (a phrase taught earlier can make a similar one understood).
CANDIDATES = (
    "could you scoot it leftwards a smidge",
    "shuffle the thing over leftwards",
    "drift it toward the left edge of things",
    "budge it leftward just slightly",
    "scootch leftwards",
    "hop it to the left hand side a tad",
    "slide on over leftwards buddy",
    "creep it a touch leftward",
    "edge it leftward a hair",
    "lean the whole thing leftward",
    "wander off to the left a little",
    "skate over toward the left",
    "inch that leftwards",
    "veer left a wee bit",
    "let it roll leftwards",
    "sidle over left",
    "ease it leftward some",
    "go left-ish for me",
    "shimmy leftwards",
    "tilt your path leftward",
)


def _percentiles(values: list[float]) -> dict[str, float]:
    array = np.asarray(values, dtype=float)
    return {"p50": float(np.percentile(array, 50)), "p95": float(np.percentile(array, 95)), "max": float(array.max()), "n": int(array.size)}


def _train_run(directory: Path) -> Path:
    from lilac_robot.models.synthetic import synthetic_episodes
    from lilac_robot.models.training import TrainConfig, train

    out = directory / "runs" / "lilac"
    train(synthetic_episodes(0, per_task=2, per_correction=2, steps=20), TrainConfig(model="lilac", epochs=1), out, progress=False)
    return out.parent


def _teaching(runs: Path, count: int) -> dict[str, Any]:
    from lilac_robot.console.episodes import ConsoleSettings, Episodes
    from lilac_robot.console.page_input import PageConsole, PageDevice

    episodes = Episodes(ConsoleSettings(run=runs), PageDevice(), PageConsole())
    runtime = episodes.runtime_for("lilac")
    totals: list[float] = []
    for phrase in CANDIDATES:
        if len(totals) == count:
            break
        if runtime.parse(phrase).accepted:
            continue
        start = time.perf_counter()
        episodes.teach(phrase, "left", "lilac")
        parse = runtime.parse(phrase)
        totals.append(1e3 * (time.perf_counter() - start))
        if not (parse.accepted and parse.taught == phrase):
            raise RuntimeError(f"the taught phrase {phrase!r} was not understood after teaching")
    if len(totals) < count:
        raise RuntimeError(f"only {len(totals)} of the benchmark's phrasings were rejected before teaching; add more")
    return {"teach_pick_to_use_ms": _percentiles(totals), "teach_index_size": runtime.index.size}


def _page(runs: Path, log_dir: Path, steps: int) -> dict[str, Any]:
    from lilac_robot.console.app import ConsoleApp
    from lilac_robot.console.browser import chromium_page, free_port
    from lilac_robot.console.episodes import ConsoleSettings, EpisodeRequest

    app = ConsoleApp(ConsoleSettings(run=runs, log_dir=log_dir), port=free_port(), light=True)
    try:
        with chromium_page(app.url, init_script=OBSERVER) as page:
            time.sleep(2.0)  # the scene's first frames
            page.evaluate("() => { window.__lilacStamps = []; }")
            app.start_episode(EpisodeRequest("pick-banana", "endeff", time_limit_s=steps / app.settings.control_rate_hz))
            while app.episodes.running:
                app.episodes.device.set_stick(0.3, 0.3)
                time.sleep(0.1)
            outcome = app.wait_episode(10.0)
            time.sleep(1.0)
            stamps = page.evaluate("() => window.__lilacStamps")
    finally:
        app.close()
    shown = [s for s in stamps if s["step"] >= 0]
    latencies = [s["pixels_ms"] - s["observation_ms"] for s in shown]
    to_dom = [s["dom_ms"] - s["observation_ms"] for s in shown]
    ran = outcome.steps if outcome is not None else 0
    return {
        "page_observation_to_pixels_ms": _percentiles(latencies),
        "page_observation_to_dom_ms": _percentiles(to_dom),
        "page_steps": ran,
        "page_steps_not_shown": int(ran - len({s["step"] for s in shown})),
        "page_rendering": "headless Chromium, software WebGL (SwiftShader), light scene",
    }


def run(args: argparse.Namespace) -> dict[str, Any]:
    quick = bool(getattr(args, "quick", False))
    load_before = os.getloadavg()
    directory = Path(tempfile.mkdtemp(prefix="lilac-bench-console-"))
    try:
        runs = _train_run(directory)
        result = _teaching(runs, 3 if quick else 10)
        shutil.rmtree(runs / "lilac" / "taught")  # the page part starts from the trained index
        result.update(_page(runs, directory / "sessions", 30 if quick else 100))
    finally:
        shutil.rmtree(directory, ignore_errors=True)
    result.update(load_average_before=list(load_before), load_average_after=list(os.getloadavg()), cpus=os.cpu_count())
    return result
