"""A real Franka Panda / FR3 behind the `Robot` protocol, through franky (libfranka's protocol).

`FrankaRobot(host)` connects to the robot's FCI (Franka Control Interface) at `host` and drives it
with Cartesian velocity motions:

* `command(twist_base, gripper)` sends `CartesianVelocityMotion(Twist(v, w))` asynchronously; franky
  hands the running motion over to the new one without a stop. Each motion holds its twist for
  `HOLD_PERIODS` control periods and then brings the arm to rest by itself, so a caller that stops
  commanding (a crashed process, a lost network) stops the arm within 2 periods plus braking,
  independently of `SafetyFilter`'s deadman. The twist is that of the tool centre point (TCP,
  between the fingertips: `kinematics.FLANGE_TO_TCP`), linear part in m/s, angular part in rad/s,
  both in the base frame; if the end effector configured in Desk is another frame, the motion's
  `ee_frame` re-targets the twist to the TCP.
* `command_joint_velocity(q_dot, gripper)` sends `JointVelocityMotion(q_dot)` the same way (held
  `HOLD_PERIODS` periods, then braking): LILA's action space.
* The gripper (franky's `Gripper`) gets a command only when the requested state changes
  (gripper >= 0.5 means closed): closing is a grasp (width 0, any final width counts as grasped),
  opening is a move to the hand's maximum width; both are asynchronous, never blocking the loop.
  The hand runs one command at a time: a request made while one is in progress is issued as soon
  as it finishes (franky's `*_async` blocks, holding the GIL, if called while another runs).
* Reflexes, lost connections and any other libfranka failure surface as `RobotFault` from the
  next call; `recover()` runs franky's automatic error recovery on request.
* `reset()` moves slowly (joint motion, dynamics factor `RESET_DYNAMICS_FACTOR`) to the home
  configuration and opens the hand. Object poses are unknown on hardware: empty dicts.

`realtime` is True: `command` returns at once and the caller paces the loop in wall time.
Observation.time_s is the robot's own clock (s since the robot started).
"""

from __future__ import annotations

import contextlib
import math
import threading
from collections.abc import Iterator
from typing import Any, Final

import numpy as np

from lilac_robot.errors import RobotFault, UserInputError
from lilac_robot.robot.base import ARM_DOF, TWIST_DIM, Observation
from lilac_robot.robot.kinematics import FLANGE_TO_TCP
from lilac_robot.world import rotations
from lilac_robot.world.arm import HOME_JOINT_POSITIONS, gripper_closed

HOLD_PERIODS: Final[float] = 2.0
"""How many control periods one velocity command is held before the arm brakes on its own."""
RESET_DYNAMICS_FACTOR: Final[float] = 0.2
"""Fraction of the robot's velocity/acceleration/jerk limits used to move home in `reset`."""
MOTION_JOIN_TIMEOUT_S: Final[float] = 30.0
"""Upper bound on waiting for the move home in `reset`, s."""
STOP_TIMEOUT_S: Final[float] = 2.0
"""Upper bound on waiting for the arm to come to rest when stopping, s."""


def _franky_errors() -> tuple[type[BaseException], ...]:
    """Every exception franky raises for a robot-side failure (it also raises bare RuntimeErrors)."""
    import franky

    return (franky.Exception, franky.GripperException, franky.InvalidMotionTypeException, RuntimeError)


class FrankaRobot:
    """A Franka arm and hand driven by TCP twists over franky (see the module docstring)."""

    realtime: bool = True

    def __init__(
        self,
        host: str,
        control_rate_hz: float = 10.0,
        *,
        relative_dynamics_factor: float = 0.5,
        gripper_speed_m_s: float = 0.05,
        grasp_force_n: float = 30.0,
        home_joint_positions: np.ndarray = HOME_JOINT_POSITIONS,
        connect_timeout_s: float = 5.0,
        enforce_realtime_kernel: bool = False,
    ) -> None:
        """Connect to the FCI at `host`; nothing moves.

        Args:
            host: robot (FCI) address.
            control_rate_hz: rate the caller commands at, Hz (sets how long each twist is held).
            relative_dynamics_factor: fraction (0, 1] of the robot's acceleration and jerk limits
                velocity motions may use.
            gripper_speed_m_s, grasp_force_n: finger speed (m/s) and grasp force (N).
            home_joint_positions: (7,) configuration `reset` returns to, rad.
            connect_timeout_s: how long to wait for the robot to answer before giving up, s.
            enforce_realtime_kernel: refuse to run without a PREEMPT_RT kernel (libfranka's
                `RealtimeConfig.Enforce`); off by default so it also runs on ordinary kernels
                and against franky-sim.

        Raises:
            UserInputError: bad arguments, or the robot cannot be reached (before anything moves).
        """
        for name, value in (
            ("control_rate_hz", control_rate_hz),
            ("gripper_speed_m_s", gripper_speed_m_s),
            ("grasp_force_n", grasp_force_n),
            ("connect_timeout_s", connect_timeout_s),
        ):
            if not math.isfinite(value) or value <= 0:
                raise UserInputError(f"{name} must be a positive number, got {value!r}; pass a positive value")
        if not 0 < relative_dynamics_factor <= 1:
            raise UserInputError(f"relative_dynamics_factor must be in (0, 1], got {relative_dynamics_factor!r}")
        self.host = host
        self.control_rate_hz = float(control_rate_hz)
        self._relative_dynamics_factor = relative_dynamics_factor
        self._gripper_speed_m_s = gripper_speed_m_s
        self._grasp_force_n = grasp_force_n
        self._home_joint_positions = np.asarray(home_joint_positions, dtype=float).reshape(ARM_DOF)
        self._hold_ms = max(1, round(1000.0 * HOLD_PERIODS / self.control_rate_hz))
        self._gripper_closed: bool | None = None  # the state last issued; None: unknown
        self._gripper_wanted_closed: bool | None = None  # the state last requested
        self._gripper_future: Any = None  # the hand's command in progress, if any
        self._robot, self._gripper = self._connect(host, connect_timeout_s, enforce_realtime_kernel)
        with self._robot_faults("reading the hand's maximum width"):
            self._gripper_max_width_m = float(self._gripper.max_width)
        self._ee_to_tcp = self._configured_ee_to_tcp()

    # -- connection ---------------------------------------------------------------------------

    @staticmethod
    def _connect(host: str, timeout_s: float, enforce_realtime_kernel: bool) -> tuple[Any, Any]:
        """Open franky's robot and gripper connections, or raise `UserInputError` saying why not.

        libfranka waits 60 s on an address that never answers (or accepts TCP and stays silent),
        so the connection is opened on a daemon thread and abandoned after `timeout_s`.
        """
        import franky

        realtime_config = franky.RealtimeConfig.Enforce if enforce_realtime_kernel else franky.RealtimeConfig.Ignore
        opened: dict[str, Any] = {}

        def open_connections() -> None:
            try:
                opened["robot"] = franky.Robot(host, realtime_config=realtime_config)
                opened["gripper"] = franky.Gripper(host)
            except Exception as error:  # reported below, in the caller's thread
                opened["error"] = error

        worker = threading.Thread(target=open_connections, name=f"franky-connect-{host}", daemon=True)
        worker.start()
        worker.join(timeout_s)
        if worker.is_alive():
            reason = f"its FCI did not answer within {timeout_s:g} s"
        elif "error" in opened:
            reason = str(opened["error"]) or type(opened["error"]).__name__
        else:
            return opened["robot"], opened["gripper"]
        raise UserInputError(f"cannot reach the Franka at {host}: {reason}; check the address and that FCI is on")

    def _configured_ee_to_tcp(self) -> Any:
        """EE_T_TCP: from the end effector configured in Desk (F_T_EE) to this project's TCP."""
        import franky

        with self._robot_faults("reading the end-effector configuration"):
            flange_to_ee = np.asarray(self._robot.state.F_T_EE.matrix)
        return franky.Affine(np.linalg.solve(flange_to_ee, FLANGE_TO_TCP))

    @contextlib.contextmanager
    def _robot_faults(self, doing: str) -> Iterator[None]:
        """Turn franky's failures while `doing` into `RobotFault` with a message a person can act on."""
        if self._robot is None:
            raise RobotFault(f"the connection to the Franka at {self.host} was closed before {doing}; open a new FrankaRobot")
        try:
            yield
        except _franky_errors() as error:
            raise RobotFault(
                f"the Franka at {self.host} failed while {doing}: {error}; the robot has stopped "
                "(clear the cause, then call recover() or restart the session)"
            ) from error

    # -- Robot protocol -----------------------------------------------------------------------

    def reset(self, seed: int | None = None) -> Observation:
        """Move home slowly and open the hand; `seed` is ignored (the real scene is not seeded)."""
        import franky

        self._stop_motion()  # a joint motion cannot take over from a running velocity motion
        with self._robot_faults("moving home"):
            self._robot.move(
                franky.JointMotion(self._home_joint_positions, relative_dynamics_factor=RESET_DYNAMICS_FACTOR), asynchronous=True
            )
            finished = self._robot.join_motion(timeout=MOTION_JOIN_TIMEOUT_S)
        if not finished:
            self._stop_motion()
            raise RobotFault(f"the Franka at {self.host} did not reach home within {MOTION_JOIN_TIMEOUT_S:.0f} s; it has been stopped")
        self._gripper_wanted_closed, self._gripper_closed = False, None  # open even if it was opened last
        hand_timeout = RobotFault(
            f"the Franka hand at {self.host} did not open within {MOTION_JOIN_TIMEOUT_S:.0f} s; check the hand in Desk"
        )
        if not self._finish_gripper_command(MOTION_JOIN_TIMEOUT_S):
            raise hand_timeout
        self._issue_gripper_command()
        if not self._finish_gripper_command(MOTION_JOIN_TIMEOUT_S):
            raise hand_timeout
        return self.observe()

    def observe(self) -> Observation:
        """Joint state, TCP pose (base frame) and finger width, read from the robot now."""
        with self._robot_faults("reading its state"):
            state = self._robot.state
            ee_pose = np.asarray(state.O_T_EE.matrix) @ self._ee_to_tcp.matrix
            gripper_width = float(self._gripper.width)
            return Observation(
                time_s=float(state.time.to_sec()),
                joint_positions=np.array(state.q, dtype=float),
                joint_velocities=np.array(state.dq, dtype=float),
                ee_position_base=ee_pose[:3, 3].copy(),
                ee_quat_base=rotations.quat_from_matrix(ee_pose[:3, :3]),
                gripper_width=gripper_width,
                reference_joint_positions=np.array(state.q_d, dtype=float),
            )

    def command(self, twist_base: np.ndarray, gripper: float) -> None:
        """Hold the TCP twist (6,) (m/s, rad/s, base frame) for the next period; gripper 0 open, 1 closed."""
        motion = self._velocity_motion(np.asarray(twist_base, dtype=float).reshape(TWIST_DIM))
        with self._robot_faults("moving"):
            self._robot.move(motion, asynchronous=True)
        self._command_gripper(gripper_closed(gripper))

    def command_joint_velocity(self, joint_velocities: np.ndarray, gripper: float) -> None:
        """Hold joint velocities (7,) rad/s for the next period (franky's `JointVelocityMotion`, held
        `HOLD_PERIODS` periods, then braking, as twists are); gripper 0 open, 1 closed."""
        import franky

        motion = franky.JointVelocityMotion(
            np.asarray(joint_velocities, dtype=float).reshape(ARM_DOF),
            duration=franky.Duration(self._hold_ms),
            relative_dynamics_factor=self._relative_dynamics_factor,
        )
        with self._robot_faults("moving"):
            self._robot.move(motion, asynchronous=True)
        self._command_gripper(gripper_closed(gripper))

    def _velocity_motion(self, twist_base: np.ndarray) -> Any:
        """A motion holding the TCP twist (6,) for `HOLD_PERIODS` control periods, then braking."""
        import franky

        return franky.CartesianVelocityMotion(
            franky.Twist(twist_base[:3], twist_base[3:]),
            duration=franky.Duration(self._hold_ms),
            relative_dynamics_factor=self._relative_dynamics_factor,
            ee_frame=self._ee_to_tcp,
        )

    def recover(self) -> bool:
        """Run franky's automatic error recovery (after a reflex); True if the robot is ready again."""
        with self._robot_faults("recovering from errors"):
            return bool(self._robot.recover_from_errors())

    @property
    def has_errors(self) -> bool:
        """Whether the robot currently reports errors (a reflex that `recover()` may clear)."""
        with self._robot_faults("reading its error state"):
            return bool(self._robot.has_errors)

    def close(self) -> None:
        """Bring the arm to rest and drop the connections (the hand keeps its grip). Safe to call twice."""
        if self._robot is None:
            return
        self._stop_motion()
        with contextlib.suppress(RobotFault):
            self._finish_gripper_command(STOP_TIMEOUT_S)
        self._robot, self._gripper, self._gripper_future = None, None, None

    # -- helpers ------------------------------------------------------------------------------

    def _command_gripper(self, closed: bool) -> None:
        """Request the hand closed or open; issue it now if the hand is free, else once it is."""
        self._gripper_wanted_closed = closed
        if self._finish_gripper_command(0.0):
            self._issue_gripper_command()

    def _finish_gripper_command(self, timeout_s: float) -> bool:
        """Wait up to `timeout_s` for the hand's command in progress; True if the hand is free.

        A finished command that raised (lost connection, hand fault) raises `RobotFault`; one that
        reports False (nothing grasped) is no fault.
        """
        if self._gripper_future is None:
            return True
        if not self._gripper_future.wait(timeout_s):
            return False
        future, self._gripper_future = self._gripper_future, None
        with self._robot_faults("moving the gripper"):
            future.get()
        return True

    def _issue_gripper_command(self) -> None:
        """Start the requested grasp or opening if it differs from the last one issued (hand free)."""
        closed = self._gripper_wanted_closed
        if closed is None or closed == self._gripper_closed:
            return
        with self._robot_faults("moving the gripper"):
            if closed:
                self._gripper_future = self._gripper.grasp_async(
                    0.0, self._gripper_speed_m_s, self._grasp_force_n, 0.005, self._gripper_max_width_m
                )
            else:
                self._gripper_future = self._gripper.move_async(self._gripper_max_width_m, self._gripper_speed_m_s)
        self._gripper_closed = closed

    def _stop_motion(self) -> None:
        """Brake any running motion to rest (a velocity motion by a zero twist, others by `stop`).

        A robot that is already gone is left as it is: there is nothing left to stop.
        """
        import franky

        with contextlib.suppress(*_franky_errors()):
            if not self._robot.is_in_control:
                return
            signal = self._robot.current_control_signal_type
            if signal == franky.ControlSignalType.CartesianVelocities:
                self._robot.move(self._velocity_motion(np.zeros(TWIST_DIM)), asynchronous=True)
            elif signal == franky.ControlSignalType.JointVelocities:
                self._robot.move(franky.JointVelocityMotion(np.zeros(ARM_DOF), duration=franky.Duration(self._hold_ms)), asynchronous=True)
            else:
                self._robot.stop()
            self._robot.join_motion(timeout=STOP_TIMEOUT_S)
