# Exercised by tests/test_study_simulated.py
"""`lilac study status`: who has finished and what is left, from the records alone.

participants_done     ids of participants with every step recorded
in_progress           {id: {"next": the first unrecorded step, "trials_left": scored trials without a record}}
trials_left           trials left of the enrolled participants plus every trial of the participants
                      the protocol plans but nobody has enrolled yet
"""

from __future__ import annotations

from typing import Any

from lilac_robot.study.record import StudyFolder


def study_status(study: StudyFolder) -> dict[str, Any]:
    """The status object of the module docstring."""
    protocol = study.protocol
    participants = study.participants()
    done: list[str] = []
    in_progress: dict[str, dict[str, Any]] = {}
    for participant in participants:
        step = participant.next_step()
        if step is None:
            done.append(participant.id)
            continue
        left = sum(1 for s in participant.schedule if s.kind == "trial" and not participant.done(s))
        in_progress[participant.id] = {"next": step.name, "trials_left": left}
    not_enrolled = max(0, protocol.participants - len(participants))
    return {
        "study": protocol.name, "simulated": study.simulated, "participants_planned": protocol.participants,
        "participants_enrolled": len(participants), "participants_done": done, "in_progress": in_progress,
        "trials_per_participant": protocol.trials_per_participant,
        "trials_left": sum(p["trials_left"] for p in in_progress.values()) + not_enrolled * protocol.trials_per_participant,
    }  # fmt: skip
