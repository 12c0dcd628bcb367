# Exercised by tests/test_study_simulated.py, tests/test_study_design.py
"""`lilac study run | simulate | report | status`: within-subjects user studies, from protocol to Fig. 4.

Every argument and the protocol are validated before anything is written or served; a bad one is
one sentence and exit code 2. `run` and `simulate` resume a study folder at its first unfinished
step (`study.record`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from lilac_robot.cli._common import path_argument
from lilac_robot.errors import UserInputError


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("study", help="user studies: run a participant on the console, simulate participants, report, status")
    actions = parser.add_subparsers(dest="study_action", required=True, metavar="ACTION")

    run = actions.add_parser("run", help="walk one participant through the protocol on the browser console")
    run.add_argument("protocol", help="protocol TOML file, or 'default' for the paper's protocol")
    run.add_argument("--participant", required=True, help="the participant's id (letters, digits, - or _, with a digit: P07); never a name")
    run.add_argument(
        "--out", type=path_argument, required=True, help="study folder (created, or resumed when it holds this protocol's study)"
    )
    run.add_argument("--run", type=path_argument, help="trained run folder with RUN/<method> models for the protocol's model conditions")
    run.add_argument(
        "--robot",
        default="sim",
        choices=("sim", "franka"),
        help="simulation (trials scored by the task) or a real Franka (scored by the proctor)",
    )
    run.add_argument("--host", help="the Franka's IP address or hostname (with --robot franka)")
    run.add_argument("--port", type=int, default=8080, help="port of the page on 127.0.0.1 (default 8080; the next free one if taken)")
    run.add_argument(
        "--light", action="store_true", help="draw the arm from its collision hulls, without shadows: for browsers without a GPU"
    )
    run.set_defaults(handler=_run)

    simulate = actions.add_parser("simulate", help="run the protocol with simulated participants (rehearsal, pipeline tests)")
    simulate.add_argument("protocol", help="protocol TOML file, or 'default' for the paper's protocol")
    simulate.add_argument("--users", default="population", help="simulated user group: population (round-robin profiles) or oracle")
    simulate.add_argument("--participants", type=int, help="simulated participants sim-01.. (default: the protocol's participants)")
    simulate.add_argument(
        "--out", type=path_argument, required=True, help="study folder (created, or resumed when it holds this protocol's simulated study)"
    )
    simulate.add_argument(
        "--run", type=path_argument, help="trained run folder with RUN/<method> models for the protocol's model conditions"
    )
    simulate.add_argument(
        "--vocab", type=path_argument, help="vocabulary of the simulated users (default: lilac_robot/users/vocabulary.json)"
    )
    simulate.set_defaults(handler=_simulate)

    report = actions.add_parser("report", help="report.md, the Fig. 4 figure, stats.json and CSVs of a study folder")
    report.add_argument("study", type=path_argument, help="study folder (lilac study run or simulate --out)")
    report.add_argument("--out", type=path_argument, required=True, help="new folder for the report")
    report.set_defaults(handler=_report)

    status = actions.add_parser("status", help="participants done and trials left, as JSON")
    status.add_argument("study", type=path_argument, help="study folder (lilac study run or simulate --out)")
    status.set_defaults(handler=_status)


def _model_runs(run: Path | None, conditions: tuple[str, ...]) -> None:
    """Refuse, before anything is written, a protocol whose model conditions have no model in RUN."""
    from lilac_robot.methods import MODEL_METHODS
    from lilac_robot.teleop.factory import resolve_run

    if run is not None and not Path(run).is_dir():
        raise UserInputError(f"{run} is not a folder; give the --out folder of lilac train")
    for method in conditions:
        if method in MODEL_METHODS:
            resolve_run(run, method)


def _progress(step) -> None:
    print(f"lilac study: {step.name} done", file=sys.stderr, flush=True)


def _run(args: argparse.Namespace) -> int:
    from lilac_robot.study.protocol import load_protocol
    from lilac_robot.study.record import StudyFolder, require_participant_id

    protocol, text = load_protocol(args.protocol)
    require_participant_id(args.participant)
    if args.robot == "franka" and not args.host:
        raise UserInputError("--robot franka needs --host with the robot's IP address or hostname")
    if not 0 < args.port < 65536:
        raise UserInputError(f"--port must be in 1..65535, got {args.port}")
    _model_runs(args.run, protocol.conditions)
    StudyFolder.check_output(args.out, text, simulated=False, users=None, run=args.run)

    from lilac_robot.console.app import ConsoleApp
    from lilac_robot.console.episodes import ConsoleSettings
    from lilac_robot.study.conduct import conduct_participant
    from lilac_robot.study.proctor import ConsoleConductor

    settings = ConsoleSettings(
        run=args.run, robot=args.robot, host=args.host, control_rate_hz=protocol.control_rate_hz, log_dir=Path(args.out)
    )
    app = ConsoleApp(settings, task=protocol.tasks[0], port=args.port, light=args.light)
    try:
        missing = [method for method in protocol.conditions if method not in app.methods]
        if missing:
            raise UserInputError(
                f"the console offers no {missing[0]} controller with --run {args.run}; train it or leave it out of the protocol"
            )
        study = StudyFolder.open_for_writing(args.out, text, simulated=False, users=None, run=args.run)
        with study.writing():
            participant = study.enrol(args.participant)
            conductor = ConsoleConductor(app, participant)
            print(
                f"lilac study: open {app.url} for participant {participant.id}; the Study panel steps through the protocol",
                file=sys.stderr,
                flush=True,
            )
            ran = conduct_participant(conductor, participant, _progress)
            conductor.finish()
    finally:
        app.close()
    print(f"lilac study: participant {args.participant} finished ({ran} steps this time); records in {args.out}", file=sys.stderr)
    return 0


def _simulate(args: argparse.Namespace) -> int:
    from lilac_robot.study.protocol import MAX_PARTICIPANTS, load_protocol
    from lilac_robot.study.record import StudyFolder
    from lilac_robot.study.simulate import SimulatedConductor, simulate_study
    from lilac_robot.users.profiles import USER_GROUPS

    protocol, text = load_protocol(args.protocol)
    if args.users not in USER_GROUPS:
        raise UserInputError(f"--users must be one of {', '.join(USER_GROUPS)}, got {args.users!r}")
    participants = protocol.participants if args.participants is None else args.participants
    if not 1 <= participants <= MAX_PARTICIPANTS:
        raise UserInputError(f"--participants must be from 1 to {MAX_PARTICIPANTS}, got {participants}")
    _model_runs(args.run, protocol.conditions)
    StudyFolder.check_output(args.out, text, simulated=True, users=args.users, run=args.run)
    conductor = SimulatedConductor(protocol, args.run, args.users, args.vocab)  # loads every model before the folder exists
    study = StudyFolder.open_for_writing(args.out, text, simulated=True, users=args.users, run=args.run)
    with study.writing():
        simulate_study(study, conductor, participants, _progress)
    print(f"lilac study: {participants} simulated participants finished; records in {args.out}", file=sys.stderr)
    return 0


def _report(args: argparse.Namespace) -> int:
    from lilac_robot.study.record import StudyFolder
    from lilac_robot.study.report import check_report_output, write_report

    study = StudyFolder.read(args.study)
    check_report_output(args.out, args.study)
    summary = write_report(study, args.out)
    finished = summary["participants"]["finished"]
    print(f"lilac study: report of {finished} finished participant(s) in {args.out}/report.md", file=sys.stderr)
    return 0


def _status(args: argparse.Namespace) -> int:
    from lilac_robot.study.record import StudyFolder
    from lilac_robot.study.status import study_status

    print(json.dumps(study_status(StudyFolder.read(args.study)), indent=2, sort_keys=True))
    return 0
