# Exercised by tests/test_world_scene.py, tests/test_expert.py
"""Grasp assist: a weld that holds an object the two fingers are already squeezing.

Friction alone holds light objects in the simulated hand, but contact-rich grasps (a thin bowl rim,
a handle bar) can slip at a 2 ms time step where the real gripper holds firmly. The assist adds a
weld equality constraint between the hand and one object, and obeys two rules:

* it engages only while the gripper is commanded closed AND both fingers (any collision geom of the
  left finger and of the right finger) are in contact with that object's geoms; the relative pose
  at that instant becomes the weld's pose, so engaging never moves anything;
* it releases as soon as the gripper is commanded open.

While the weld holds an object the weld alone carries it: the finger-object contacts would only
repeat what the weld already enforces, at ~half the cost of a carrying substep. So engaging also
switches the robot-object contacts of the held object off (collision bits, see `objects.py`:
the fingers' conaffinity becomes 0 and the object's conaffinity loses the robot bit, so no finger
touches it; for the cup, whose skin only touches the robot, no robot geom touches it; other
objects still touch the arm links through their own contype) and releasing restores them. With
no contact to stop them the position-servoed fingers would close through the object, so the
world then holds the gripper servo at the opening the fingers had when the weld engaged
(`held_gripper_opening_m`; `World.set_gripper`): the reported gripper width stays the physical
grip width. The fingers still touch everything else (table, other objects) as before.

The marbles are never welded. Its state (which object, relative pose, grip opening) is part of
`World.get_state`.
"""

from __future__ import annotations

from typing import Final

import mujoco
import numpy as np

from lilac_robot.world.objects import ROBOT_CONTYPE

NO_OBJECT: Final[int] = -1
STATE_SIZE: Final[int] = 1 + 7 + 1  # object index, relative pose (pos 3, quat 4), grip opening (m)


class GraspAssist:
    """Weld bookkeeping for a compiled scene with one inactive hand weld per graspable object."""

    def __init__(self, model: mujoco.MjModel, object_names: tuple[str, ...], hand_body: str = "hand"):
        self.model = model
        self.object_names = object_names
        self.hand_body_id = model.body(hand_body).id
        self.object_body_ids = np.array([model.body(n).id for n in object_names])
        self.weld_ids = np.array([model.equality(weld_name(n)).id for n in object_names])
        self._left_finger = model.body("left_finger").id
        self._right_finger = model.body("right_finger").id
        self._object_index_of_body = np.full(model.nbody, NO_OBJECT)
        self._object_index_of_body[self.object_body_ids] = np.arange(len(object_names))
        self._finger_geoms = np.flatnonzero(np.isin(model.geom_bodyid, [self._left_finger, self._right_finger]))
        self._finger_conaffinity = model.geom_conaffinity[self._finger_geoms].copy()
        self._object_geoms = [np.flatnonzero(model.geom_bodyid == body) for body in self.object_body_ids]
        self._object_conaffinity = [model.geom_conaffinity[geoms].copy() for geoms in self._object_geoms]
        self.held_index: int = NO_OBJECT
        self.held_gripper_opening_m: float = 0.0

    @property
    def held_object(self) -> str | None:
        """Name of the welded object, or None."""
        return None if self.held_index == NO_OBJECT else self.object_names[self.held_index]

    def touching_both_fingers(self, data: mujoco.MjData) -> int:
        """Index of an object in contact with both fingers (the lowest if several), or NO_OBJECT."""
        if data.ncon == 0:
            return NO_OBJECT
        bodies = self.model.geom_bodyid[data.contact.geom]  # (ncon, 2)
        touched = self._object_index_of_body[bodies]  # graspable object index per side, or NO_OBJECT
        left = np.concatenate([touched[bodies[:, 1] == self._left_finger, 0], touched[bodies[:, 0] == self._left_finger, 1]])
        right = np.concatenate([touched[bodies[:, 1] == self._right_finger, 0], touched[bodies[:, 0] == self._right_finger, 1]])
        # One slot per object plus a last one that collects NO_OBJECT (index -1).
        on_left = np.zeros(len(self.object_names) + 1, dtype=bool)
        on_right = np.zeros(len(self.object_names) + 1, dtype=bool)
        on_left[left] = True
        on_right[right] = True
        both = np.flatnonzero(on_left[:-1] & on_right[:-1])
        return int(both[0]) if len(both) else NO_OBJECT

    def update(self, data: mujoco.MjData, gripper_closed: bool, gripper_opening_m: float) -> None:
        """Apply the engage / release rules for the current contacts and gripper command.

        `gripper_opening_m` is the gripper's current opening (the servo's tendon length, m), kept
        as the opening to hold if the weld engages now.
        """
        if not gripper_closed:
            if self.held_index != NO_OBJECT:
                self.release(data)
            return
        if self.held_index == NO_OBJECT:
            index = self.touching_both_fingers(data)
            if index != NO_OBJECT:
                self._engage(data, index, self._relative_pose(data, index), gripper_opening_m)

    def release(self, data: mujoco.MjData) -> None:
        if self.held_index != NO_OBJECT:
            data.eq_active[self.weld_ids[self.held_index]] = 0
        self._set_robot_contacts(self.held_index, enabled=True)
        self.held_index = NO_OBJECT

    def _set_robot_contacts(self, index: int, enabled: bool) -> None:
        """Switch the robot-object contacts of object `index` off (see the module docstring) or back on."""
        if index == NO_OBJECT:
            return
        geoms, conaffinity = self._object_geoms[index], self._object_conaffinity[index]
        if enabled:
            self.model.geom_conaffinity[self._finger_geoms] = self._finger_conaffinity
            self.model.geom_conaffinity[geoms] = conaffinity
        else:
            self.model.geom_conaffinity[self._finger_geoms] = 0
            self.model.geom_conaffinity[geoms] = conaffinity & ~ROBOT_CONTYPE

    def _relative_pose(self, data: mujoco.MjData, index: int) -> np.ndarray:
        """Pose of the object in the hand frame: (R_h^T (p_o - p_h), q_h^-1 q_o)."""
        hand_pos, hand_quat = data.xpos[self.hand_body_id], data.xquat[self.hand_body_id]
        body = self.object_body_ids[index]
        rel_pos = data.xmat[self.hand_body_id].reshape(3, 3).T @ (data.xpos[body] - hand_pos)
        hand_inv = np.zeros(4)
        mujoco.mju_negQuat(hand_inv, hand_quat)
        rel_quat = np.zeros(4)
        mujoco.mju_mulQuat(rel_quat, hand_inv, data.xquat[body])
        return np.concatenate([rel_pos, rel_quat])

    def _engage(self, data: mujoco.MjData, index: int, relative_pose: np.ndarray, gripper_opening_m: float) -> None:
        weld = self.weld_ids[index]
        # eq_data of a weld: anchor (3), relative pose of body2 in body1 (pos 3, quat 4), torquescale.
        self.model.eq_data[weld, 0:3] = 0.0
        self.model.eq_data[weld, 3:10] = relative_pose
        data.eq_active[weld] = 1
        self._set_robot_contacts(index, enabled=False)
        self.held_index = index
        self.held_gripper_opening_m = gripper_opening_m

    def get_state(self, data: mujoco.MjData) -> np.ndarray:
        if self.held_index == NO_OBJECT:
            return np.concatenate([[NO_OBJECT], np.zeros(8)])
        weld_pose = self.model.eq_data[self.weld_ids[self.held_index], 3:10]
        return np.concatenate([[self.held_index], weld_pose, [self.held_gripper_opening_m]])

    def set_state(self, data: mujoco.MjData, state: np.ndarray) -> None:
        """Restore from `get_state` output; eq_active itself is restored with the physics state."""
        index = int(round(state[0]))
        self._set_robot_contacts(self.held_index, enabled=True)
        self.held_index = NO_OBJECT
        if index != NO_OBJECT:
            weld = self.weld_ids[index]
            self.model.eq_data[weld, 0:3] = 0.0
            self.model.eq_data[weld, 3:10] = state[1:8]
            self._set_robot_contacts(index, enabled=False)
            self.held_index = index
            self.held_gripper_opening_m = float(state[8])


def weld_name(object_name: str) -> str:
    """Name of the hand-object weld equality for `object_name`."""
    return f"grasp_{object_name}"


def add_grasp_welds(spec: mujoco.MjSpec, object_names: tuple[str, ...], hand_body: str = "hand") -> None:
    """Add one inactive weld (hand -> object) per name to `spec`."""
    for name in object_names:
        eq = spec.add_equality()
        eq.name = weld_name(name)
        eq.type = mujoco.mjtEq.mjEQ_WELD
        eq.objtype = mujoco.mjtObj.mjOBJ_BODY
        eq.name1 = hand_body
        eq.name2 = name
        eq.active = False
        eq.solref = [0.01, 1.0]
