"""FrankaRobot over the real libfranka protocol (franky) against franky-sim on loopback.

Each server is started by the test (`python -m franky_sim.run_server`), binds the first free
127.x.y.z address it finds, and is stopped afterwards; every wait is bounded so a broken server
fails the test instead of hanging the suite.
"""

from __future__ import annotations

import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pytest

from lilac_robot.errors import RobotFault, UserInputError
from lilac_robot.robot.franka import FrankaRobot
from lilac_robot.robot.kinematics import tcp_pose
from lilac_robot.world.arm import HOME_JOINT_POSITIONS
from lilac_robot.robot.safety import SafetyFilter

pytestmark = pytest.mark.xdist_group("franky")

SERVER_START_TIMEOUT_S = 60.0
CONTROL_PERIOD_S = 0.1
ADDRESS_LINE = re.compile(r"Connect to the server using '([^']+)'")


@dataclass
class FrankySimServer:
    process: subprocess.Popen[str]
    host: str

    def kill(self) -> None:
        """Kill the server outright, as a crash or a pulled cable would."""
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGKILL)
        self.process.wait(timeout=10)

    def stop(self) -> None:
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGINT)
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.kill()


def start_server() -> FrankySimServer:
    """Start franky-sim (MuJoCo) and return once it prints the address it listens on."""
    process = subprocess.Popen(
        [sys.executable, "-u", "-m", "franky_sim.run_server", "--simulator", "mujoco"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
        env={**os.environ, "MUJOCO_GL": "egl"},
    )
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in process.stdout], daemon=True).start()  # type: ignore[union-attr]
    seen: list[str] = []
    deadline = time.monotonic() + SERVER_START_TIMEOUT_S
    while time.monotonic() < deadline:
        try:
            line = lines.get(timeout=0.5)
        except queue.Empty:
            if process.poll() is not None:
                break
            continue
        seen.append(line)
        match = ADDRESS_LINE.search(line)
        if match:
            return FrankySimServer(process, match.group(1))
    FrankySimServer(process, "").kill()
    pytest.fail(f"franky-sim did not start within {SERVER_START_TIMEOUT_S:.0f} s; its output:\n{''.join(seen)}")


@pytest.fixture(scope="module")
def server() -> Iterator[FrankySimServer]:
    running = start_server()
    yield running
    running.stop()


@pytest.fixture()
def franka(server: FrankySimServer) -> Iterator[FrankaRobot]:
    robot = FrankaRobot(server.host, control_rate_hz=1 / CONTROL_PERIOD_S)
    yield robot
    robot.close()


def wait_for(condition, timeout_s: float, period_s: float = 0.05) -> bool:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(period_s)
    return False


def tcp_at_rest(robot: SafetyFilter, window_s: float = 0.1, tolerance_m: float = 2e-4) -> bool:
    before = robot.observe().ee_position_base
    time.sleep(window_s)
    return bool(np.linalg.norm(robot.observe().ee_position_base - before) < tolerance_m)


def test_connect_and_observe(franka: FrankaRobot) -> None:
    assert franka.realtime is True and franka.control_rate_hz == 10.0
    first = franka.observe()
    assert first.joint_positions.shape == (7,) and first.joint_velocities.shape == (7,)
    expected_position, expected_quat = tcp_pose(first.joint_positions)  # the robot's own model vs ours
    np.testing.assert_allclose(first.ee_position_base, expected_position, atol=1e-3)
    assert abs(np.dot(first.ee_quat_base, expected_quat)) > 1 - 1e-6
    assert 0.0 <= first.gripper_width <= 0.08
    assert first.object_positions_base == {} and first.object_quats_base == {}
    time.sleep(0.05)
    assert franka.observe().time_s > first.time_s
    assert not franka.has_errors and franka.recover()


def test_reset_moves_home_and_opens_the_hand(franka: FrankaRobot) -> None:
    franka.command(np.array([0.0, 0.03, 0.0, 0.0, 0.0, 0.0]), 1.0)  # moving, hand closing
    time.sleep(CONTROL_PERIOD_S)
    home = franka.reset(seed=0)
    np.testing.assert_allclose(home.joint_positions, HOME_JOINT_POSITIONS, atol=0.03)  # franky-sim tracks to ~20 mrad
    assert home.gripper_width > 0.075


def test_5_cm_move_along_x_at_the_commanded_speed(franka: FrankaRobot) -> None:
    speed_m_s, distance_m = 0.05, 0.05
    robot = SafetyFilter(franka)  # the path every session takes; closing it closes `franka` too
    try:
        moved, cruise_speed_m_s = drive_along_x(robot, speed_m_s, distance_m)
    finally:
        robot.close()
    assert abs(moved[0] - distance_m) < 0.005 and abs(moved[1]) < 0.005 and abs(moved[2]) < 0.005, moved
    assert cruise_speed_m_s == pytest.approx(speed_m_s, rel=0.1)


def test_joint_velocity_through_the_safety_filter_turns_the_base_joint(franka: FrankaRobot) -> None:
    speed_rad_s, turn_rad = 0.1, 0.1
    robot = SafetyFilter(franka)  # LILA's action space, on the path every command takes
    try:
        start = robot.observe().joint_positions
        for _ in range(60):  # at most 6 s wall time; closed loop, so a loaded machine only slows it
            remaining_rad = turn_rad - (robot.observe().joint_positions[0] - start[0])
            if remaining_rad < 0.001:
                break
            q_dot = np.zeros(7)
            q_dot[0] = min(speed_rad_s, remaining_rad / CONTROL_PERIOD_S)  # slow down over the last period
            robot.command_joint_velocity(q_dot, 0.0)
            time.sleep(CONTROL_PERIOD_S)
        robot.command_joint_velocity(np.zeros(7), 0.0)
        assert wait_for(lambda: tcp_at_rest(robot), timeout_s=5.0), "the arm never came to rest"
        moved = robot.observe().joint_positions - start
        assert robot.counters.rejected == 0 and robot.counters.joint_limit_clipped == 0 and robot.counters.speed_clipped == 0
    finally:
        robot.close()
    assert moved[0] == pytest.approx(turn_rad, abs=0.01), moved  # the commanded joint, and only it, turned
    assert np.all(np.abs(moved[1:]) < 0.01), moved


def drive_along_x(robot: SafetyFilter, speed_m_s: float, distance_m: float) -> tuple[np.ndarray, float]:
    """Command +x at `speed_m_s` (slowing over the last period) until `distance_m` is covered.

    Returns the TCP displacement at rest (m, base frame) and the speed measured over the cruise
    on the robot's own clock (m/s), skipping the first period (acceleration).
    """
    start = robot.observe()
    cruise: list[tuple[float, float]] = []  # (robot time s, x m) while the full speed was held
    for _ in range(60):  # at most 6 s wall time
        observation = robot.observe()
        remaining_m = distance_m - (observation.ee_position_base[0] - start.ee_position_base[0])
        if remaining_m < 0.001:
            break
        commanded = min(speed_m_s, remaining_m / CONTROL_PERIOD_S)  # slow down over the last period
        if commanded == speed_m_s:
            cruise.append((observation.time_s, observation.ee_position_base[0]))
        robot.command(np.array([commanded, 0, 0, 0, 0, 0]), 0.0)
        time.sleep(CONTROL_PERIOD_S)
    robot.command(np.zeros(6), 0.0)
    assert wait_for(lambda: tcp_at_rest(robot), timeout_s=5.0), "the arm never came to rest"
    assert robot.counters.speed_clipped == 0 and robot.counters.rejected == 0
    (t0, x0), (t1, x1) = cruise[1], cruise[-1]
    return robot.observe().ee_position_base - start.ee_position_base, (x1 - x0) / (t1 - t0)


def test_gripper_closes_and_opens_without_blocking(franka: FrankaRobot) -> None:
    started = time.monotonic()
    franka.command(np.zeros(6), 1.0)
    assert time.monotonic() - started < 0.05, "closing the gripper blocked the control loop"
    assert wait_for(lambda: (franka.command(np.zeros(6), 1.0), franka.observe().gripper_width)[1] < 0.005, timeout_s=5.0)
    franka.command(np.zeros(6), 0.0)
    assert wait_for(lambda: (franka.command(np.zeros(6), 0.0), franka.observe().gripper_width)[1] > 0.075, timeout_s=5.0)


def test_server_killed_mid_motion_raises_robot_fault() -> None:
    doomed = start_server()
    try:
        robot = FrankaRobot(doomed.host, control_rate_hz=1 / CONTROL_PERIOD_S)
        for _ in range(3):
            robot.command(np.array([0.05, 0, 0, 0, 0, 0]), 0.0)
            time.sleep(CONTROL_PERIOD_S)
        doomed.kill()
        with pytest.raises(RobotFault, match=rf"the Franka at {re.escape(doomed.host)} failed while .*the robot has stopped"):
            for _ in range(50):  # libfranka notices the silence after about 1 s; give it 5 s
                robot.command(np.array([0.05, 0, 0, 0, 0, 0]), 0.0)
                robot.observe()
                time.sleep(CONTROL_PERIOD_S)
        started = time.monotonic()
        robot.close()
        robot.close()
        assert time.monotonic() - started < 5.0, "closing a robot whose server died must not hang"
    finally:
        doomed.kill()


@pytest.mark.parametrize("host", ["127.254.254.254", "no-such-robot.invalid", "10.255.255.1"])
def test_unreachable_host_is_a_user_input_error(host: str) -> None:
    started = time.monotonic()
    with pytest.raises(UserInputError, match=rf"cannot reach the Franka at {re.escape(host)}: .*check the address and that FCI is on"):
        FrankaRobot(host, connect_timeout_s=0.5)
    assert time.monotonic() - started < 5.0


@pytest.mark.parametrize("arguments", [{"control_rate_hz": 0.0}, {"control_rate_hz": float("nan")}, {"relative_dynamics_factor": 1.5}])
def test_bad_arguments_are_refused_before_connecting(arguments: dict[str, float]) -> None:
    with pytest.raises(UserInputError, match=next(iter(arguments))):
        FrankaRobot("127.254.254.254", **arguments)  # type: ignore[arg-type]
