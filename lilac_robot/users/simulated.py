"""A simulated user: privileged task knowledge in, `UserInput`s out, the same rules for every method.

The user never touches the robot or the scene. Each control step it looks at the observation and
the controller's current control space (what a person sees on the robot and the overlay) and:

1. *Wants*: the scripted expert's command for this observation (`data.expert.ScriptedExpert`),
   a twist w (base frame) and a gripper state. The expert re-plans from the observation, so it
   keeps giving a sensible w however imperfectly the robot has been driven.
2. *Speaks* the instruction at the start (methods with language): a phrasing of the task from the
   evaluation vocabulary, or, in the `ambiguous` condition, an underspecified one. If no control
   space appears within `rephrase_time_s` (the utterance was not understood) it says another.
   Once the instruction takes effect it *judges* it for `judge_time_s`, correcting nothing: if
   the motion it offered made too little progress on average, the instruction was
   misunderstood (an ambiguous one grounded to the wrong object) and the user says the task
   again, specifically, as a person would ("no, the banana into the basket").
3. *Steers*: z* = the box-constrained least-squares z reproducing w through the control space
   (`decisions.best_joystick`); the achievable motion is a = B^T z*. Without a control space
   (imitation) a is the motion it sees the robot make.
4. *Grips*: presses the gripper toggle when the expert's gripper state differs from the state the
   user has commanded (methods with a gripper button).
5. *Corrects* (methods that accept corrections): when progress(a, w) < `stuck_progress` for
   `stuck_time_s`, it names the missing direction: the pure correction (or `tilt-cup` while
   pouring) with the largest component of the residual w - a (`decisions.missing_direction`),
   phrased from the vocabulary. It ends the correction (end-correction button, or repeating the
   instruction where the method has no button) when w stays misaligned with the correction's
   direction for `end_time_s`, when stuck inside the correction, or after `max_correction_s`.
   A correction the display does not show in force within `unheard_time_s` was not understood:
   it is said once more in another phrasing, then dropped.
6. *Switches modes* (end-effector control): stays at least `mode_dwell_s` in a mode; then, if a
   mode it has seen offers progress better by `mode_switch_margin`, presses "cycle" until it is
   there; if the current mode is stuck and not every mode has been seen, cycles to explore.
7. *Gives up* (presses stop) when over the last `give_up_time_s` the control space offered too
   little progress on nearly every step (`give_up_stuck_fraction`): no correction, mode or
   restatement got it moving, as a study participant stops a stalled trial.

Imperfections (`profiles.UserProfile`) act only on what leaves the user: smoothing and noise on z,
a reaction delay on the whole `UserInput`, and occasionally the wrong phrasing for a correction.
Randomness comes from one `numpy.random.Generator` seeded per episode, so episodes are repeatable.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import numpy as np

from lilac_robot.control.base import ControlSpace, UserInput
from lilac_robot.intents import CORRECTION_IDS, correction_twist_base
from lilac_robot.robot.base import Command, Observation
from lilac_robot.users.decisions import best_joystick, direction_alignment, missing_direction, progress, twist_weights, weighted_norm
from lilac_robot.users.traits import METHOD_TRAITS, Planner
from lilac_robot.users.profiles import DecisionRules, UserProfile
from lilac_robot.users.vocabulary import Vocabulary
from lilac_robot.world.tasks import POUR_TASK_IDS
from lilac_robot.world import rotations
from lilac_robot.world.arm import gripper_closed

TILT_INTENT = "tilt-cup"


def _reached(timer_s: float, threshold_s: float) -> bool:
    """Whether a timer summed from control periods has reached a threshold (robust to float sums)."""
    return timer_s + 1e-9 >= threshold_s


def observed_twist_base(previous: Observation, current: Observation) -> np.ndarray:
    """The TCP twist (m/s, rad/s, base frame) between two observations, by finite differences."""
    dt = current.time_s - previous.time_s
    if dt <= 0:
        return np.zeros(6)
    linear = (np.asarray(current.ee_position_base) - np.asarray(previous.ee_position_base)) / dt
    angular = rotations.rotvec_between(previous.ee_quat_base, current.ee_quat_base) / dt
    return np.concatenate([linear, angular])


class SimulatedUser:
    """An input source for the session loop: `reset(observation)`, then `poll(observation, space)`.

    Counters and the episode story: `corrections`, `mode_switches`, `correction_active` (True while
    a correction the user said is in force, as far as the user knows), `events` ((time s, text)).
    """

    def __init__(
        self,
        task: str,
        method: str,
        profile: UserProfile,
        vocabulary: Vocabulary,
        seed: int,
        control_rate_hz: float,
        *,
        ambiguous: bool = False,
        rules: DecisionRules = DecisionRules(),
        planner: Planner | None = None,
    ) -> None:
        """`planner` defaults to `ScriptedExpert(task)`; tests may pass a fixed plan instead."""
        if method not in METHOD_TRAITS:
            raise ValueError(f"unknown method {method!r}; known: {', '.join(METHOD_TRAITS)}")
        self.task, self.method, self.profile, self.vocabulary = task, method, profile, vocabulary
        self.traits = METHOD_TRAITS[method]
        self.rules, self.ambiguous = rules, ambiguous
        self.dt = 1.0 / control_rate_hz
        self.weights = twist_weights(rules.angular_weight_m_per_rad)
        self.delay_steps = int(round(profile.reaction_delay_s * control_rate_hz))
        self.rng = np.random.default_rng(seed)
        if planner is None:
            from lilac_robot.data.expert import ScriptedExpert  # the world's expert loads MuJoCo helpers

            planner = ScriptedExpert(task, control_rate_hz)
        self.expert: Planner = planner
        self._candidates = {intent: correction_twist_base(intent) for intent in CORRECTION_IDS}

    # -- episode state -------------------------------------------------------------------------
    def reset(self, observation: Observation) -> None:
        """Start an episode at `observation`: nothing said, gripper open, first mode."""
        self.expert.reset(observation)
        self.corrections = 0
        self.mode_switches = 0
        self.correction_active = False
        self.events: list[tuple[float, str]] = []
        self.want: Command | None = None
        self._instruction: str | None = None
        self._since_spoken_s = 0.0
        self._gripper_closed = False
        self._z = np.zeros(2)
        self._stuck_s = 0.0
        self._recent_stuck: deque[bool] = deque(maxlen=max(1, int(round(self.rules.give_up_time_s / self.dt))))
        self.gave_up = False
        self.restatements = 0
        self._judging_s: float | None = None
        self._judged_progress: list[float] = []
        self._correction_intent: str | None = None
        self._spoken_intent = ""
        self._correction_text = ""
        self._correction_shown = self._correction_rephrased = False
        self._unshown_s = 0.0
        self._correction_direction = np.zeros(6)
        self._in_correction_s = 0.0
        self._misaligned_s = 0.0
        self._previous: Observation | None = None
        self._mode_bases: dict[str, np.ndarray] = {}
        self._mode_order: list[str] = []
        self._all_modes_seen = False
        self._mode_target: str | None = None
        self._in_mode_s = 0.0
        self._pending: deque[UserInput] = deque(UserInput() for _ in range(self.delay_steps))

    def close(self) -> None:
        """Nothing to release (the `InputSource` protocol)."""

    @property
    def stuck_s(self) -> float:
        """How long (s) the control space in force has offered too little progress, up to now."""
        return self._stuck_s

    def resume(self, gripper_closed: bool) -> None:
        """Take the arm back after someone else drove it (`control.takeover`): the decisions still
        on their way (reaction delay) are dropped, the stick is let go, the stall timers and the
        decision to give up start over, and the gripper is believed to be as it is now."""
        self._pending = deque(UserInput() for _ in range(self.delay_steps))
        self._z = np.zeros(2)
        self._stuck_s = 0.0
        self._recent_stuck.clear()
        self.gave_up = False
        self._gripper_closed = gripper_closed

    def _note(self, time_s: float, text: str) -> None:
        self.events.append((round(time_s, 2), text))

    def _say(self, time_s: float, text: str, description: str) -> None:
        self._note(time_s, f'{description}: "{text}"')

    def _phrase(self, intent: str) -> str:
        options = self.vocabulary.phrasings[intent]
        return options[int(self.rng.integers(len(options)))]

    def _another_phrasing(self, pool: Sequence[str], last: str | None) -> str:
        """A random phrasing from `pool`, other than `last` when the pool has another."""
        choices = [text for text in pool if text != last] or list(pool)
        return choices[int(self.rng.integers(len(choices)))]

    def _speak_instruction(self, t: float, description: str) -> str:
        """Say the task (the ambiguous pool only for the very first utterance) and start judging it."""
        pool = (
            self.vocabulary.ambiguous[self.task] if self.ambiguous and self._instruction is None else self.vocabulary.phrasings[self.task]
        )
        self._instruction = self._another_phrasing(pool, self._instruction)
        self._since_spoken_s = 0.0
        self._start_judging()
        self._say(t, self._instruction, description)
        return self._instruction

    # -- one step --------------------------------------------------------------------------------
    def poll(self, observation: Observation, control_space: ControlSpace | None) -> UserInput:
        """This step's input (decided now, delivered after the user's reaction delay)."""
        decision = self._decide(observation, control_space)
        self._previous = observation
        self._pending.append(decision)
        return self._pending.popleft()

    def _decide(self, observation: Observation, space: ControlSpace | None) -> UserInput:
        t = observation.time_s
        self.want = self.expert.act(observation)
        want_twist = np.asarray(self.want.twist_base, dtype=float)
        utterance: str | None = None
        end_correction = cycle_mode = gripper_toggle = False

        # Instruction (and re-phrasing it when it was not understood).
        if self.traits.speaks_instruction:
            self._since_spoken_s += self.dt
            not_understood = self.traits.joystick and space is None and _reached(self._since_spoken_s, self.rules.rephrase_time_s)
            if self._instruction is None or not_understood:
                utterance = self._speak_instruction(t, "gave the instruction" if self._instruction is None else "rephrased the instruction")

        # Steering: the best z through the space in force, and what it achieves.
        if self.traits.joystick and space is not None:
            z_target = best_joystick(space.basis_twist_base, want_twist, self.weights)
            achieved = space.twist(z_target)
        else:
            z_target = np.zeros(2)
            achieved = observed_twist_base(self._previous, observation) if self._previous is not None else want_twist
        wants_motion = weighted_norm(want_twist, self.weights) >= self.rules.min_want_mps
        progress_now = progress(achieved, want_twist, self.weights)
        stuck_now = wants_motion and progress_now < self.rules.stuck_progress
        self._stuck_s = self._stuck_s + self.dt if stuck_now else 0.0
        self._recent_stuck.append(stuck_now)
        if self._gives_up(t):
            return UserInput(stop=True)
        if utterance is None and self._judging_s is not None and (space is not None or not self.traits.joystick):
            utterance = self._judge_instruction(t, progress_now if wants_motion else None)

        # Gripper.
        wants_closed = gripper_closed(float(self.want.gripper))
        if self.traits.gripper_button and wants_closed != self._gripper_closed:
            gripper_toggle = True
            self._gripper_closed = wants_closed
            self._note(t, "closed the gripper" if wants_closed else "opened the gripper")

        # Corrections.
        if self.traits.correction_end is not None and utterance is None and self._instruction is not None and self._judging_s is None:
            if self.correction_active:
                utterance = self._unheard_correction(t, space)
                if utterance is None and self.correction_active:
                    end, utterance = self._maybe_end_correction(t, want_twist)
                    end_correction = end and self.traits.correction_end == "button"
            elif _reached(self._stuck_s, self.rules.stuck_time_s):
                utterance = self._start_correction(t, want_twist - achieved)

        # End-effector modes.
        if self.traits.modes and space is not None and wants_motion:
            cycle_mode = self._maybe_cycle_mode(t, space, want_twist)
            if cycle_mode:
                z_target = np.zeros(2)  # the press changes the mode this step: let go of the stick

        z = self.profile.smoothing * self._z + (1.0 - self.profile.smoothing) * z_target
        self._z = z
        if self.profile.input_noise_std > 0:
            z = z + self.rng.normal(0.0, self.profile.input_noise_std, size=2)
        return UserInput(
            z=np.clip(z, -1.0, 1.0),
            gripper_toggle=gripper_toggle,
            end_correction=end_correction,
            cycle_mode=cycle_mode,
            utterance=utterance,
        )

    def _start_judging(self) -> None:
        self._judging_s = 0.0
        self._judged_progress = []

    def _judge_instruction(self, t: float, progress_now: float | None) -> str | None:
        """Watch the instruction's motion; the specific task phrasing if it proved misunderstood."""
        assert self._judging_s is not None
        self._judging_s += self.dt
        if progress_now is not None:
            self._judged_progress.append(progress_now)
        if not _reached(self._judging_s, self.rules.judge_time_s):
            return None
        self._judging_s = None
        misunderstood = bool(self._judged_progress) and float(np.mean(self._judged_progress)) < self.rules.stuck_progress
        if not misunderstood or self.restatements >= self.rules.max_restatements:
            return None
        self.restatements += 1
        self._stuck_s = 0.0
        return self._speak_instruction(t, "restated the instruction (misunderstood)")

    def _gives_up(self, t: float) -> bool:
        """True from the step at which the last `give_up_time_s` were (nearly) all stuck."""
        window = self._recent_stuck
        if not self.gave_up and len(window) == window.maxlen and sum(window) >= self.rules.give_up_stuck_fraction * len(window):
            self.gave_up = True
            self._note(t, f"gave up (no progress for {self.rules.give_up_time_s:g} s)")
        return self.gave_up

    def _start_correction(self, t: float, residual_twist: np.ndarray) -> str | None:
        """Say the correction naming the missing direction, or None if none expresses it."""
        candidates = dict(self._candidates)
        if self.task in POUR_TASK_IDS and self._gripper_closed and TILT_INTENT in self.vocabulary.phrasings:
            tilt = np.concatenate([np.zeros(3), residual_twist[3:5], [0.0]])  # roll/pitch part of the residual
            candidates[TILT_INTENT] = tilt
        intent, score = missing_direction(residual_twist, candidates, self.weights)
        if score < self.rules.min_correction_mps:
            return None
        spoken_intent = intent
        if self.rng.random() < self.profile.wrong_phrasing_prob:
            others = [i for i in CORRECTION_IDS if i != intent]
            spoken_intent = others[int(self.rng.integers(len(others)))]
        text = self._phrase(spoken_intent)
        self.corrections += 1
        self.correction_active = True
        self._correction_intent, self._spoken_intent, self._correction_text = intent, spoken_intent, text
        self._correction_shown, self._correction_rephrased, self._unshown_s = False, False, 0.0
        self._correction_direction = candidates[intent]
        self._in_correction_s = self._misaligned_s = 0.0
        self._stuck_s = 0.0
        self._say(t, text, f"said a correction ({intent})" if spoken_intent == intent else f"misspoke a correction (meant {intent})")
        return text

    def _unheard_correction(self, t: float, space: ControlSpace | None) -> str | None:
        """The correction said again in another phrasing when the display has not shown it in force
        within `unheard_time_s` (it was not understood); not shown a second time, it is dropped."""
        if self._correction_shown or space is None:  # no display to look at (imitation)
            return None
        if space.utterance == self._correction_text:
            self._correction_shown = True
            return None
        self._unshown_s += self.dt
        if not _reached(self._unshown_s, self.rules.unheard_time_s):
            return None
        if self._correction_rephrased:
            self.correction_active = False
            self._stuck_s = 0.0
            self._note(t, f"dropped the correction ({self._correction_intent}: not understood)")
            return None
        self._correction_text = self._another_phrasing(self.vocabulary.phrasings[self._spoken_intent], self._correction_text)
        self._correction_rephrased, self._unshown_s = True, 0.0
        self._stuck_s = self._in_correction_s = self._misaligned_s = 0.0  # a fresh attempt
        self._say(t, self._correction_text, f"rephrased the correction ({self._correction_intent})")
        return self._correction_text

    def _maybe_end_correction(self, t: float, want_twist: np.ndarray) -> tuple[bool, str | None]:
        """(end now?, utterance to say when the method ends corrections by repeating the instruction)."""
        self._in_correction_s += self.dt
        aligned = direction_alignment(want_twist, self._correction_direction, self.weights) >= self.rules.end_alignment
        self._misaligned_s = 0.0 if aligned else self._misaligned_s + self.dt
        reason = None
        if _reached(self._misaligned_s, self.rules.end_time_s):
            reason = "no longer needed"
        elif _reached(self._stuck_s, self.rules.stuck_time_s):
            reason = "not helping"
        elif _reached(self._in_correction_s, self.rules.max_correction_s):
            reason = "held too long"
        if reason is None:
            return False, None
        self.correction_active = False
        self._stuck_s = 0.0
        self._note(t, f"ended the correction ({self._correction_intent}: {reason})")
        if self.traits.correction_end == "repeat-instruction":
            assert self._instruction is not None
            self._say(t, self._instruction, "repeated the instruction")
            return True, self._instruction
        return True, None

    def _maybe_cycle_mode(self, t: float, space: ControlSpace, want_twist: np.ndarray) -> bool:
        if any(pending.cycle_mode for pending in self._pending):
            return False  # wait until the last press has reached the controller
        label = space.label
        if label not in self._mode_bases:
            self._mode_bases[label] = np.asarray(space.basis_twist_base, dtype=float)
            self._mode_order.append(label)
        elif self._mode_order and label == self._mode_order[0] and len(self._mode_order) > 1:
            self._all_modes_seen = True
        if self._mode_target is not None and label != self._mode_target:
            return self._press_cycle(t)
        if self._mode_target == label:
            self._mode_target = None
            self._in_mode_s = 0.0
        self._in_mode_s += self.dt
        if not _reached(self._in_mode_s, self.rules.mode_dwell_s):
            return False

        def mode_progress(basis: np.ndarray) -> float:
            z = best_joystick(basis, want_twist, self.weights)
            return progress(basis.T @ z, want_twist, self.weights)

        current = mode_progress(self._mode_bases[label])
        best_label = max(self._mode_bases, key=lambda name: mode_progress(self._mode_bases[name]))
        if best_label != label and mode_progress(self._mode_bases[best_label]) > current + self.rules.mode_switch_margin:
            self._mode_target = best_label
            return self._press_cycle(t)
        if current < self.rules.stuck_progress and not self._all_modes_seen and _reached(self._stuck_s, self.rules.mode_dwell_s):
            self._in_mode_s = 0.0
            return self._press_cycle(t)
        return False

    def _press_cycle(self, t: float) -> bool:
        self.mode_switches += 1
        self._note(t, "switched the end-effector mode")
        return True
