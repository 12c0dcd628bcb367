"""`lilac demo [--out DIR]`: generate a little data, train LILAC, watch a simulated user correct it.

With no arguments: uses (or builds) the cached dataset and LILAC model (see
`lilac_robot.evaluation.demo`), runs one simulated-user episode on pick-banana that includes a
correction, prints what happened step by step, and writes `lilac-demo/demo.mp4`,
`lilac-demo/trajectory.png` and `lilac-demo/episode.json`. The output folder is replaced as a
whole once the new one is complete.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from lilac_robot.io import require_writable_parent


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("demo", help="train LILAC on a small generated dataset and narrate one corrected episode")
    parser.add_argument("--out", type=Path, default=Path("lilac-demo"), help="output folder (default lilac-demo; replaced)")
    parser.add_argument("--cache", type=Path, help="cache folder for the dataset and model (default: $LILAC_CACHE_DIR/demo or ~/.cache/lilac-robot/demo)")
    parser.add_argument("--no-video", action="store_true", help="skip rendering the MP4 (faster)")
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    require_writable_parent(args.out)
    from lilac_robot.evaluation.demo import choose_demo_episode, demo_cache_dir, ensure_dataset, ensure_run, write_demo_outputs
    from lilac_robot.evaluation.runner import EpisodeRunner
    from lilac_robot.io import atomic_directory
    from lilac_robot.users.vocabulary import load_vocabulary

    started = time.perf_counter()

    def say(text: str) -> None:
        print(f"[{time.perf_counter() - started:5.0f} s] {text}", flush=True)

    cache = args.cache if args.cache is not None else demo_cache_dir()
    data = ensure_dataset(cache, say)
    run = ensure_run(cache, data, say)
    runner = EpisodeRunner({"lilac": run}, load_vocabulary())
    say("a noise-free simulated user now drives LILAC on pick-banana with a 2-D joystick and language")
    episode = choose_demo_episode(runner, say, render=not args.no_video)
    print("\nwhat happened:")
    for line in episode.narration:
        print(f"  {line}")
    with atomic_directory(args.out, replace=True) as tmp:
        names = write_demo_outputs(tmp, episode)
    say(f"wrote {', '.join(str(args.out / name) for name in names)}")
    return 0 if episode.record.success else 1
