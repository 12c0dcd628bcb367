"""The fixed vocabulary of intents, their alpha labels, and the user's frame.

Every utterance in the system maps to one intent id. Instructions are the five task ids of the
paper's user study (alpha = 1: they need grounded scene context), corrections name a direction in
the user's static frame (alpha = 0: no scene context needed), and two in-between corrections need
some grounding (alpha = 0.5). Other layers and their tests rely on these ids; do not rename them.

`STOP_INTENT` stands apart: "stop", "halt", "don't move" halt the arm (zero motion at once, any
correction dropped) whatever the model. It is decided from the words alone
(`language.reading`), before and independent of the sentence encoder, so no similarity threshold
can miss it; it has no control space and no alpha label, and it is not one of `INTENT_IDS`, which
datasets, training phrasings and evaluation vocabularies are checked against: no model is trained
on it, and a simulated user never says it from its vocabulary.

The user's frame
----------------
The person stands behind the robot's base and looks along the base frame's +x axis, across the
table. Their "forward" is base +x, "left" is base +y, "up" is base +z. `USER_FROM_BASE` rotates
base-frame vectors into the user's frame; it is the identity for this viewpoint, and is kept as an
explicit matrix so that a lab with another viewpoint changes one constant.
"""

from __future__ import annotations

from typing import Final, Literal

import numpy as np

IntentKind = Literal["instruction", "correction", "in-between"]

TASK_IDS: Final[tuple[str, ...]] = (
    "pick-banana",
    "pick-fruit-basket",
    "pick-cereal",
    "pour-cereal",
    "pour-coffee",
)
CORRECTION_IDS: Final[tuple[str, ...]] = (
    "left",
    "right",
    "forward",
    "backward",
    "up",
    "down",
    "twist-left",
    "twist-right",
)
IN_BETWEEN_IDS: Final[tuple[str, ...]] = ("lower-bowl", "tilt-cup")
INTENT_IDS: Final[tuple[str, ...]] = TASK_IDS + CORRECTION_IDS + IN_BETWEEN_IDS
STOP_INTENT: Final[str] = "stop"

ALPHA_BY_KIND: Final[dict[str, float]] = {"instruction": 1.0, "in-between": 0.5, "correction": 0.0}
ALPHA_VALUES: Final[tuple[float, ...]] = (0.0, 0.5, 1.0)

# Rotation taking base-frame vectors to the user's frame (see the module docstring).
USER_FROM_BASE: Final[np.ndarray] = np.eye(3)

# Unit end-effector twist (vx, vy, vz, wx, wy, wz) in the *user* frame for each pure correction.
# twist-left turns the gripper counter-clockwise seen from above (positive yaw about user +z).
_CORRECTION_TWIST_USER: Final[dict[str, tuple[float, ...]]] = {
    "left": (0, 1, 0, 0, 0, 0),
    "right": (0, -1, 0, 0, 0, 0),
    "forward": (1, 0, 0, 0, 0, 0),
    "backward": (-1, 0, 0, 0, 0, 0),
    "up": (0, 0, 1, 0, 0, 0),
    "down": (0, 0, -1, 0, 0, 0),
    "twist-left": (0, 0, 0, 0, 0, 1),
    "twist-right": (0, 0, 0, 0, 0, -1),
}


def intent_kind(intent: str) -> IntentKind:
    """Return whether `intent` is an instruction, a correction or in-between; raise on unknown ids."""
    if intent in TASK_IDS:
        return "instruction"
    if intent in CORRECTION_IDS:
        return "correction"
    if intent in IN_BETWEEN_IDS:
        return "in-between"
    raise KeyError(f"unknown intent id {intent!r}; valid ids are: {', '.join(INTENT_IDS)}")


def episode_kind_of(intent: str) -> str:
    """The `metadata.kind` of a demonstration of `intent`: `task` for a task id, else its intent kind."""
    return "task" if intent in TASK_IDS else intent_kind(intent)


def alpha_label(intent: str) -> float:
    """The gate value an intent is labelled with: 1 instruction, 0.5 in-between, 0 correction."""
    return ALPHA_BY_KIND[intent_kind(intent)]


def correction_twist_base(intent: str) -> np.ndarray:
    """Unit 6-D twist direction (base frame) a pure correction asks for.

    The user-frame direction d_user is rotated into the base frame with R = USER_FROM_BASE^T,
    separately for the linear and the angular part: (R v, R w).
    """
    if intent not in _CORRECTION_TWIST_USER:
        raise KeyError(f"{intent!r} is not a pure correction; valid: {', '.join(CORRECTION_IDS)}")
    d_user = np.asarray(_CORRECTION_TWIST_USER[intent], dtype=float)
    base_from_user = USER_FROM_BASE.T
    return np.concatenate([base_from_user @ d_user[:3], base_from_user @ d_user[3:]])
