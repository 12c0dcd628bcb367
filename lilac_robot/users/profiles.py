# Exercised by tests/test_users_simulated.py
"""Who the simulated users are: the decision rules all of them share, and their imperfections.

`DecisionRules` are the thresholds of the decision rules (see `users.simulated`); they are the same
for every user and every method. `UserProfile` holds one user's human-like imperfections:

    reaction_delay_s     every decision reaches the controller this much later (rounded to whole
                         control steps); the user reacts to what it saw, not to what is now.
    smoothing            the stick follows the chosen z through a first-order low-pass,
                         z_t = s z_{t-1} + (1 - s) z*_t  (s = 0: instant, s -> 1: sluggish).
    input_noise_std      Gaussian noise (deflection units) added to the stick, then clipped to [-1, 1].
    wrong_phrasing_prob  chance that a correction comes out as a phrasing of another correction.

`ORACLE` has none of these; `POPULATION` is five distinct users spanning quick-and-precise to
slow-and-noisy, used round-robin over episodes for study-style results.
"""

from __future__ import annotations

from dataclasses import dataclass

from lilac_robot.users.decisions import DEFAULT_ANGULAR_WEIGHT_M_PER_RAD


@dataclass(frozen=True)
class DecisionRules:
    """Thresholds of the shared decision rules (units in the names; "progress" as in `decisions`).

    Attributes:
        angular_weight_m_per_rad: c of the weighted twist space W = diag(1, 1, 1, c, c, c).
        min_want_mps: a wanted twist smaller than this (weighted norm) means "nothing to do now".
        stuck_progress: progress below this counts as "the control space cannot get me there".
        stuck_time_s: how long progress must stay below `stuck_progress` before the user acts
            (says a correction, or ends the correction in force).
        min_correction_mps: a correction is said only if the missing motion along the named
            direction is at least this fast (weighted); nothing is said for a residual no
            correction can express (a wrist pitch) or one too small to bother with.
        end_alignment: a correction is no longer needed once the cosine between the wanted twist
            and the correction's direction stays below this ...
        end_time_s: ... for this long.
        max_correction_s: a correction in force this long is ended regardless.
        rephrase_time_s: with no control space this long after speaking, say the instruction again.
        unheard_time_s: a correction the display has not shown in force this long after it was
            said was not understood (longer than any reaction delay, shorter than `stuck_time_s`).
        judge_time_s: after an instruction takes effect the user watches its motion this long
            before correcting anything; if the mean progress it offered stayed below
            `stuck_progress`, the instruction was misunderstood and the user says the task again,
            specifically (at most `max_restatements` times per episode).
        max_restatements: see `judge_time_s`.
        give_up_time_s: the user gives up (presses stop) when, over this long, progress stayed
            below `stuck_progress` on at least `give_up_stuck_fraction` of the steps.
        give_up_stuck_fraction: see `give_up_time_s`.
        mode_switch_margin: switch end-effector mode only if another mode's progress is better by this.
        mode_dwell_s: stay at least this long in a mode before judging it.
    """

    angular_weight_m_per_rad: float = DEFAULT_ANGULAR_WEIGHT_M_PER_RAD
    min_want_mps: float = 0.005
    stuck_progress: float = 0.3
    stuck_time_s: float = 0.8
    min_correction_mps: float = 0.015
    end_alignment: float = 0.2
    end_time_s: float = 0.3
    max_correction_s: float = 5.0
    rephrase_time_s: float = 1.0
    unheard_time_s: float = 0.5
    judge_time_s: float = 1.5
    max_restatements: int = 1
    give_up_time_s: float = 10.0
    give_up_stuck_fraction: float = 0.9
    mode_switch_margin: float = 0.25
    mode_dwell_s: float = 0.3


@dataclass(frozen=True)
class UserProfile:
    """One simulated user's imperfections (see the module docstring)."""

    name: str
    reaction_delay_s: float = 0.0
    smoothing: float = 0.0
    input_noise_std: float = 0.0
    wrong_phrasing_prob: float = 0.0

    def __post_init__(self) -> None:
        if self.reaction_delay_s < 0 or self.input_noise_std < 0:
            raise ValueError(f"{self.name}: delay and noise must be non-negative")
        if not 0.0 <= self.smoothing < 1.0:
            raise ValueError(f"{self.name}: smoothing must be in [0, 1), got {self.smoothing}")
        if not 0.0 <= self.wrong_phrasing_prob <= 1.0:
            raise ValueError(f"{self.name}: wrong_phrasing_prob must be in [0, 1], got {self.wrong_phrasing_prob}")


ORACLE = UserProfile(name="oracle")

POPULATION: tuple[UserProfile, ...] = (
    UserProfile("user-1", reaction_delay_s=0.1, smoothing=0.3, input_noise_std=0.05, wrong_phrasing_prob=0.05),
    UserProfile("user-2", reaction_delay_s=0.2, smoothing=0.5, input_noise_std=0.10, wrong_phrasing_prob=0.10),
    UserProfile("user-3", reaction_delay_s=0.3, smoothing=0.6, input_noise_std=0.05, wrong_phrasing_prob=0.0),
    UserProfile("user-4", reaction_delay_s=0.1, smoothing=0.2, input_noise_std=0.15, wrong_phrasing_prob=0.15),
    UserProfile("user-5", reaction_delay_s=0.2, smoothing=0.4, input_noise_std=0.08, wrong_phrasing_prob=0.05),
)

USER_GROUPS: dict[str, tuple[UserProfile, ...]] = {"oracle": (ORACLE,), "population": POPULATION}


def profile_for_episode(group: str, episode_index: int) -> UserProfile:
    """The user of episode `episode_index` in `group` ("oracle" or "population", round-robin)."""
    profiles = USER_GROUPS[group]
    return profiles[episode_index % len(profiles)]
