"""A proctored study trial on a real-robot backend: franky-sim over the libfranka protocol, the
console in headless Chromium. With no simulated task to judge it, the trial is scored by the
proctor's Success button on the Study panel, and the record says so."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest
from test_franka import start_server

from lilac_robot.console.app import ConsoleApp
from lilac_robot.console.browser import CHROMIUM, chromium_page, free_port
from lilac_robot.console.episodes import ConsoleSettings
from lilac_robot.study.conduct import conduct_participant
from lilac_robot.study.proctor import ConsoleConductor
from lilac_robot.study.record import StudyFolder
from lilac_robot.teleop.log import read_session_log

pytestmark = [
    pytest.mark.xdist_group("franky"),
    pytest.mark.skipif(not CHROMIUM.exists(), reason="needs Debian's chromium (scripts/setup.sh installs it)"),
]

PROTOCOL = """\
[study]
conditions = ["endeff"]
practice_seconds = 0
trial_seconds = 2

[questionnaire]
items = []
[[questionnaire.custom]]
key = "comments"
prompt = "Anything else?"
scale = "text"
"""


def test_on_a_real_robot_backend_the_proctor_scores_the_trial(tmp_path: Path) -> None:
    server = start_server()
    failures: list[BaseException] = []
    try:
        study = StudyFolder.open_for_writing(tmp_path / "study", PROTOCOL, simulated=False, users=None, run=None)
        app = ConsoleApp(
            ConsoleSettings(run=None, robot="franka", host=server.host, log_dir=tmp_path / "sessions"), port=free_port(), light=True
        )
        try:
            with study.writing():
                participant = study.enrol("P02")
                conductor = ConsoleConductor(app, participant)

                def walk() -> None:
                    try:
                        conduct_participant(conductor, participant)
                    except BaseException as error:  # reported by the test thread
                        failures.append(error)

                worker = threading.Thread(target=walk, daemon=True)
                with chromium_page(app.url) as page:
                    worker.start()
                    page.get_by_role("button", name="Start trial").click(no_wait_after=True)
                    page.get_by_text("Did the participant succeed?", exact=False).wait_for()
                    assert not participant.record_path(next(s.name for s in participant.schedule if s.kind == "trial")).exists()
                    page.get_by_role("button", name="Success").click(no_wait_after=True)
                    page.get_by_role("button", name="Start questionnaire").click(no_wait_after=True)
                    field = page.get_by_role("dialog")
                    field.get_by_text("Anything else?").wait_for()
                    field.get_by_role("button", name="Submit").click(no_wait_after=True)  # free text may stay empty
                    worker.join(60)
                assert not worker.is_alive(), "the study did not finish"
        finally:
            app.close()
    finally:
        server.kill()
    if failures:
        raise failures[0]
    trial = participant.read(next(s.name for s in participant.schedule if s.kind == "trial"))
    assert trial["success"] is True and trial["scored_by"] == "proctor" and trial["failure_cause"] is None
    assert trial["measures"]["task_success"] is None  # a real arm has no simulated verdict
    log = read_session_log(participant.log_path(trial["step"]))
    assert log.header["robot"] == "franka" and "task" not in log.end
    assert participant.read("1-endeff/questionnaire")["answers"] == {"comments": ""}
