# Exercised by tests/test_bench_children.py
"""Where an evaluation episode's CPU time goes, with the checkout on PYTHONPATH (see `_children.py`).

Run as a script by `lilac bench profile`. It does in one process what one evaluation worker does:
start the interpreter, import the harness, compile the scene (the first `World`), load every
method's model (`EpisodeRunner.controller`, which also starts the sentence encoder), then run the
episodes of the plan one after another. During the episodes, the functions in `INSTRUMENTED` are
wrapped to add their *exclusive* thread CPU time (`time.thread_time_ns`, minus the time of
instrumented functions they call) to a category; what no wrapper covers is `unattributed`.
A function missing in the checkout (another commit) is left out and listed in `not_instrumented`.
The start-up phases are process CPU seconds (`time.process_time`), the interpreter's start
included in the first.

Arguments: methods, tasks, conditions, users (user groups), episodes (per cell), run_dirs.
"""

import importlib
import json
import sys
import time
from typing import Any
from collections import defaultdict
from pathlib import Path

interpreter_cpu_s = time.process_time()

# (category, module, attribute): the function whose exclusive CPU time goes to the category.
INSTRUMENTED = (
    ("physics (mj_step)", "mujoco", "mj_step"),
    ("grasp assist (World.step around mj_step)", "lilac_robot.world.scene", "World.step"),
    ("episode setup (World, resets)", "lilac_robot.world.scene", "World.__init__"),
    ("episode setup (World, resets)", "lilac_robot.world.scene", "World.reset"),
    ("episode setup (World, resets)", "lilac_robot.robot.sim", "SimRobot.__init__"),
    ("episode setup (World, resets)", "lilac_robot.robot.sim", "SimRobot.reset"),
    ("IK", "lilac_robot.robot.sim", "TwistIK.joint_velocities"),  # before robot/twist_ik.py
    ("IK", "lilac_robot.robot.twist_ik", "TwistIK.joint_velocities"),
    ("robot command (SimRobot.command around IK and physics)", "lilac_robot.robot.sim", "SimRobot.command"),
    ("observation", "lilac_robot.robot.sim", "SimRobot.observe"),
    ("task checks", "lilac_robot.world.tasks", "Task.evaluate"),
    ("safety filter", "lilac_robot.robot.safety", "SafetyFilter.command"),
    ("safety filter", "lilac_robot.robot.safety", "SafetyFilter.observe"),
    ("controller decode", "lilac_robot.control.latent", "LatentActionController.step"),
    ("controller decode", "lilac_robot.control.latent", "LatentActionController.control_space"),
    ("controller decode", "lilac_robot.control.latent", "LatentActionController.reset"),
    ("controller decode", "lilac_robot.control.endeff", "EndEffectorController.step"),
    ("controller decode", "lilac_robot.control.endeff", "EndEffectorController.control_space"),
    ("controller decode", "lilac_robot.control.endeff", "EndEffectorController.reset"),
    ("controller decode", "lilac_robot.control.imitation", "ImitationController.step"),
    ("controller decode", "lilac_robot.control.imitation", "ImitationController.control_space"),
    ("controller decode", "lilac_robot.control.imitation", "ImitationController.reset"),
    ("language (utterance -> exemplar, gate)", "lilac_robot.models.runtime", "UtteranceParser.parse"),  # before language/parser.py
    ("language (utterance -> exemplar, gate)", "lilac_robot.language.parser", "UtteranceParser.parse"),
    ("user decisions: expert", "lilac_robot.data.expert", "ScriptedExpert.act"),
    ("user decisions: expert", "lilac_robot.data.expert", "ScriptedExpert.reset"),
    ("user decisions: rules", "lilac_robot.users.simulated", "SimulatedUser.poll"),
    ("user decisions: rules", "lilac_robot.users.simulated", "SimulatedUser.reset"),
    ("user decisions: rules", "lilac_robot.users.simulated", "SimulatedUser.__init__"),
    ("session loop", "lilac_robot.evaluation.runner", "run_session"),
    ("logging", "lilac_robot.teleop.log", "SessionLogWriter.write"),
    ("episode runner (records, bookkeeping)", "lilac_robot.evaluation.runner", "EpisodeRunner.run"),
    ("episode runner (records, bookkeeping)", "lilac_robot.evaluation.records", "EpisodeRecord.to_json"),
)

exclusive_ns: dict[str, int] = defaultdict(int)
_stack: list[list[int]] = []  # per active wrapped call: [start ns, ns spent in wrapped callees]


def _wrapped(category, function):
    def wrapper(*args, **kwargs):
        frame = [time.thread_time_ns(), 0]
        _stack.append(frame)
        try:
            return function(*args, **kwargs)
        finally:
            _stack.pop()
            elapsed = time.thread_time_ns() - frame[0]
            exclusive_ns[category] += elapsed - frame[1]
            if _stack:
                _stack[-1][1] += elapsed

    return wrapper


def instrument() -> list[str]:
    """Wrap every function of `INSTRUMENTED` that exists; returns the ones that do not."""
    missing = []
    wrapped: dict[int, set[str]] = {}
    for category, module_name, attribute in INSTRUMENTED:
        try:
            owner: Any = importlib.import_module(module_name)
        except ModuleNotFoundError:  # a checkout from before the module existed
            missing.append(f"{module_name}.{attribute}")
            continue
        *path, name = attribute.split(".")
        for part in path:
            owner = getattr(owner, part, None)
        if owner is None or not hasattr(owner, name):
            missing.append(f"{module_name}.{attribute}")
            continue
        if id(owner) in wrapped and name in wrapped[id(owner)]:
            continue  # the same function reached through a module that imports it
        wrapped.setdefault(id(owner), set()).add(name)
        setattr(owner, name, _wrapped(category, getattr(owner, name)))
    return missing


def main() -> None:
    plan = json.loads(sys.argv[1])
    cpu = time.process_time()
    import torch

    from lilac_robot.evaluation.plan import plan_episodes
    from lilac_robot.evaluation.runner import EpisodeRunner
    from lilac_robot.users.vocabulary import load_vocabulary
    from lilac_robot.world.scene import World

    torch.set_num_threads(1)  # as the harness's workers
    imports_s = time.process_time() - cpu
    cpu = time.process_time()
    World(0)
    scene_s = time.process_time() - cpu
    methods, tasks, conditions = tuple(plan["methods"]), tuple(plan["tasks"]), tuple(plan["conditions"])
    cpu = time.process_time()
    runner = EpisodeRunner({m: Path(p) for m, p in plan["run_dirs"].items()}, load_vocabulary(None))
    for method in methods:
        runner.controller(method)
    models_s = time.process_time() - cpu
    specs = [spec for users in plan["users"] for spec in plan_episodes(methods, tasks, conditions, users, plan["episodes"])]
    missing = instrument()
    simulated_s = 0.0
    started = time.thread_time_ns()
    for spec in specs:
        simulated_s += runner.run(spec).time_s
    total_ns = time.thread_time_ns() - started
    attributed = sum(exclusive_ns.values())
    Path(plan["result_path"]).write_text(
        json.dumps(
            {
                "startup_cpu_s": {
                    "interpreter": interpreter_cpu_s,
                    "imports": imports_s,
                    "scene compile (first World)": scene_s,
                    "model loading (every method, sentence encoder)": models_s,
                },
                "episodes": len(specs),
                "simulated_s": simulated_s,
                "episode_cpu_s": total_ns / 1e9,
                "categories_cpu_s": {name: ns / 1e9 for name, ns in exclusive_ns.items()} | {"unattributed": (total_ns - attributed) / 1e9},
                "not_instrumented": missing,
            }
        )
    )


if __name__ == "__main__":
    main()
