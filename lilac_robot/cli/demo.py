"""`lilac demo [--out DIR]`: generate a little data, train LILAC, watch a simulated user correct it.

With no arguments: uses (or builds) the cached dataset and LILAC model (see
`lilac_robot.evaluation.demo`), runs one simulated-user episode on pick-banana that includes a
correction, prints what happened step by step, and writes `lilac-demo/demo.mp4`,
`lilac-demo/trajectory.png` and `lilac-demo/episode.json`. The output folder is replaced as a
whole once the new one is complete, and only if it is an earlier demo's output holding nothing
else (checked before anything runs).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from lilac_robot.cli._common import path_argument


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("demo", help="train LILAC on a small generated dataset and narrate one corrected episode")
    parser.add_argument(
        "--out", type=path_argument, default=Path("lilac-demo"), help="output folder (default lilac-demo; an earlier demo's is replaced)"
    )
    parser.add_argument(
        "--cache",
        type=path_argument,
        help="cache folder for the dataset and model (default: $LILAC_CACHE_DIR/demo or ~/.cache/lilac-robot/demo)",
    )
    parser.add_argument("--no-video", action="store_true", help="skip rendering the MP4 (faster)")
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from lilac_robot.evaluation.demo import (
        DEMO_FILES,
        DEMO_KIND,
        choose_demo_episode,
        demo_cache_dir,
        ensure_dataset,
        ensure_run,
        write_demo_outputs,
    )
    from lilac_robot.evaluation.runner import EpisodeRunner
    from lilac_robot.folders import atomic_directory, check_output_folder
    from lilac_robot.users.vocabulary import load_vocabulary

    cache = args.cache if args.cache is not None else demo_cache_dir()
    check_output_folder(args.out, DEMO_KIND, replace=True, inputs=[cache], legacy_files=DEMO_FILES)

    started = time.perf_counter()

    def say(text: str) -> None:
        print(f"[{time.perf_counter() - started:5.0f} s] {text}", flush=True)

    data = ensure_dataset(cache, say)
    run = ensure_run(cache, data, say)
    runner = EpisodeRunner({"lilac": run}, load_vocabulary())
    say("a noise-free simulated user now drives LILAC on pick-banana with a 2-D joystick and language")
    episode = choose_demo_episode(runner, say, render=not args.no_video)
    print("\nwhat happened:")
    for line in episode.narration:
        print(f"  {line}")
    with atomic_directory(args.out, DEMO_KIND, replace=True, inputs=[cache], legacy_files=DEMO_FILES) as tmp:
        names = write_demo_outputs(tmp, episode)
    say(f"wrote {', '.join(str(args.out / name) for name in names)}")
    return 0 if episode.record.success else 1
