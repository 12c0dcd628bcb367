"""Taking the arm over (`control.takeover`) in real sessions: MuJoCo physics behind the safety filter,
the real end-effector controller as the one under test and the scripted expert's plan as the takeover
(`control.plan`)."""

from __future__ import annotations

import numpy as np

from lilac_robot.control.base import UserInput
from lilac_robot.control.endeff import EndEffectorController
from lilac_robot.control.plan import PlanController
from lilac_robot.data.expert import ScriptedExpert
from lilac_robot.control.takeover import TakeoverController
from lilac_robot.robot.base import GRIPPER_CLOSED
from lilac_robot.robot.safety import SafetyFilter
from lilac_robot.robot.sim import SimRobot
from lilac_robot.teleop.input import ScriptedInput
from lilac_robot.teleop.session import StepInfo, run_session
from lilac_robot.world.scene import World

TASK, SEED = "pick-banana", 2


def test_the_expert_takes_over_grasps_and_hands_back_a_closed_hand() -> None:
    robot = SafetyFilter(SimRobot(World(SEED), task=TASK))
    start = robot.reset(SEED)
    expert = ScriptedExpert(TASK, robot.control_rate_hz)
    expert.reset(start)
    controller = TakeoverController(EndEffectorController(), PlanController(expert.act, name="expert"))
    controller.reset(start)
    still = UserInput(z=np.zeros(2))
    script = (
        [UserInput(z=np.array([0.0, 1.0]), takeover=True)]
        + [still] * 70
        + [UserInput(takeover=True)]
        + [UserInput(z=np.array([0.0, 1.0]))] * 5
    )
    steps: list[tuple[StepInfo, bool]] = []
    run_session(robot, controller, ScriptedInput(script), on_step=lambda info: steps.append((info, controller.status().intervening)))

    switch_in, switch_out = steps[0][0], steps[71][0]
    for switching in (switch_in, switch_out):  # a press commands zero twist, whatever the stick says
        assert not np.any(switching.command.twist_base)
    assert all(flag for _, flag in steps[:71]) and not any(flag for _, flag in steps[71:])
    during = steps[1:71]
    assert sum(np.linalg.norm(info.command.twist_base) > 0.01 for info, _ in during) > 30  # the expert drove, the stick was idle
    grasped = [info.command.gripper for info, _ in during]
    assert grasped[-1] == GRIPPER_CLOSED, "the expert should have closed the hand on the banana within 7 s"
    back = steps[72:]
    assert all(info.command.gripper == GRIPPER_CLOSED for info, _ in back)  # handed back closed: nothing dropped
    assert controller.primary.gripper.command == GRIPPER_CLOSED
    np.testing.assert_allclose(back[-1][0].command.twist_base, EndEffectorController().control_space(start).twist(np.array([0.0, 1.0])))
    assert robot.observe().gripper_width < 0.06  # still holding the banana
