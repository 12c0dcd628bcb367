"""The simulated user's decision rules, step by step.

These tests drive the user with a *fixed plan* standing in for the scripted expert, so that the
wanted motion is known exactly and each rule (correct, end the correction, grip, switch modes,
delay) can be checked in isolation; the end-to-end episodes with the real expert, world and models
are in tests/test_evaluation_runner.py. Control spaces are either hand-made bases (standing in for
a model's basis, which here only needs to be a (2, 6) matrix) or the real EndEffectorController.
"""

import numpy as np

from lilac_robot.control.base import ControlSpace
from lilac_robot.control.endeff import EndEffectorController
from lilac_robot.intents import correction_twist_base
from lilac_robot.robot.base import Command, Observation
from lilac_robot.users.profiles import POPULATION, UserProfile
from lilac_robot.users.simulated import SimulatedUser, observed_twist_base
from lilac_robot.users.vocabulary import load_vocabulary

VOCABULARY = load_vocabulary()
RATE_HZ = 10.0


class FixedPlan:
    """Wants `twist` with `gripper`; the test changes them between steps."""

    def __init__(self, twist, gripper=0.0):
        self.twist, self.gripper = np.asarray(twist, float), gripper

    def reset(self, observation):
        pass

    def act(self, observation):
        return Command(twist_base=self.twist.copy(), gripper=self.gripper)


def observation(step, position=(0.4, 0.0, 0.3)):
    return Observation(
        time_s=step / RATE_HZ,
        joint_positions=np.zeros(7),
        joint_velocities=np.zeros(7),
        ee_position_base=np.asarray(position, float),
        ee_quat_base=np.array([1.0, 0, 0, 0]),
        gripper_width=0.08,
    )


def space(*rows, utterance="x", kind="instruction"):
    """A latent controller's control space: `utterance` in force, as an instruction or a correction."""
    return ControlSpace(basis_twist_base=np.array(rows, float), label=f"{kind}: {utterance}", utterance=utterance)


X_AND_Z = space([0.1, 0, 0, 0, 0, 0], [0, 0, 0.1, 0, 0, 0])


def make_user(method, plan, profile=UserProfile("test"), seed=0, ambiguous=False):
    user = SimulatedUser("pick-banana", method, profile, VOCABULARY, seed, RATE_HZ, ambiguous=ambiguous, planner=plan)
    user.reset(observation(0))
    return user


JUDGE_STEPS = 15  # DecisionRules.judge_time_s = 1.5 s at 10 Hz


def test_lilac_user_instructs_corrects_the_missing_direction_and_ends_the_correction():
    plan = FixedPlan(0.08 * correction_twist_base("forward"))
    user = make_user("lilac", plan)
    first = user.poll(observation(0), None)
    assert first.utterance in VOCABULARY.phrasings["pick-banana"]
    # the instruction's space goes forward as wanted: judged understood, nothing said
    assert all(user.poll(observation(step), X_AND_Z).utterance is None for step in range(1, 1 + JUDGE_STEPS))
    plan.twist = 0.08 * correction_twist_base("left")
    said = []
    for step in range(16, 27):  # the space offers x and z only: nothing goes left
        said.append(user.poll(observation(step), X_AND_Z).utterance)
    corrections = [text for text in said if text is not None]
    assert len(corrections) == 1 and corrections[0] in VOCABULARY.phrasings["left"]
    assert said.index(corrections[0]) == 7  # stuck for 0.8 s = 8 steps (steps 16..23)
    assert user.correction_active and user.corrections == 1 and user.restatements == 0
    # the display shows the correction in force and its space can go left: z follows, no further words
    shown = space([0, 0.1, 0, 0, 0, 0], [0, 0, 0.1, 0, 0, 0], utterance=corrections[0], kind="correction")
    step_input = user.poll(observation(27), shown)
    np.testing.assert_allclose(step_input.z, [0.8, 0.0], atol=1e-9)
    assert step_input.utterance is None and not step_input.end_correction
    plan.twist = 0.08 * correction_twist_base("up")  # "left" is no longer needed
    ends = [user.poll(observation(28 + k), shown).end_correction for k in range(4)]
    assert ends == [False, False, True, False]  # misaligned for 0.3 s, then the button
    assert not user.correction_active
    assert any("ended the correction (left: no longer needed)" in text for _, text in user.events)


def test_lila_and_nolang_users_never_correct():
    for method in ("lila", "nolang"):
        user = make_user(method, FixedPlan(0.08 * correction_twist_base("left")))
        inputs = [user.poll(observation(step), X_AND_Z) for step in range(30)]
        spoken_at = [step for step, i in enumerate(inputs) if i.utterance is not None]
        assert user.corrections == 0
        # LILA: the instruction, then (its space offered no progress for 1.5 s) the task again, once
        assert spoken_at == ([0, JUDGE_STEPS] if method == "lila" else [])


def test_unanswered_instruction_is_rephrased_and_ambiguous_first_utterance():
    user = make_user("lilac", FixedPlan(np.zeros(6)), ambiguous=True)
    utterances = [user.poll(observation(step), None).utterance for step in range(12)]
    spoken = [text for text in utterances if text is not None]
    assert spoken[0] in VOCABULARY.ambiguous["pick-banana"]
    assert spoken[1] in VOCABULARY.phrasings["pick-banana"] and utterances.index(spoken[1]) == 10


def test_gripper_toggle_follows_the_wanted_state_once():
    plan = FixedPlan(np.zeros(6))
    user = make_user("lilac", plan)
    toggles = []
    for step in range(6):
        plan.gripper = 1.0 if step >= 2 else 0.0
        toggles.append(user.poll(observation(step), X_AND_Z).gripper_toggle)
    assert toggles == [False, False, True, False, False, False]
    imitation = make_user("imitation", plan)
    assert not any(imitation.poll(observation(s), None).gripper_toggle for s in range(4))


def test_endeff_user_explores_then_switches_to_the_best_mode_with_the_real_controller():
    plan = FixedPlan(0.08 * correction_twist_base("up"))
    user = make_user("endeff", plan)
    controller = EndEffectorController()
    controller.reset(observation(0))
    for step in range(15):
        obs = observation(step)
        controller.step(user.poll(obs, controller.control_space(obs)), obs)
    assert controller.mode == "[z, roll]"
    plan.twist = 0.08 * correction_twist_base("forward")  # [x, y] was seen first: go back to it
    for step in range(15, 30):
        obs = observation(step)
        command = controller.step(user.poll(obs, controller.control_space(obs)), obs)
    assert controller.mode == "[x, y]"
    assert command.twist_base[0] > 0.07
    assert user.mode_switches == controller.mode_switches == 3  # 1 to explore, 2 to wrap around


def test_reaction_delay_shifts_every_decision():
    profile = UserProfile("slow", reaction_delay_s=0.3)
    user = make_user("lilac", FixedPlan(np.zeros(6)), profile=profile)
    inputs = [user.poll(observation(step), X_AND_Z) for step in range(5)]
    assert [i.utterance is not None for i in inputs] == [False, False, False, True, False]


def test_noisy_users_are_deterministic_per_seed_and_stay_in_bounds():
    def run(seed):
        user = make_user("lilac", FixedPlan(0.3 * correction_twist_base("forward")), profile=POPULATION[3], seed=seed)
        return np.array([user.poll(observation(step), X_AND_Z).z for step in range(20)])

    first, again, other = run(7), run(7), run(8)
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)
    assert np.all(np.abs(first) <= 1.0)


def test_observed_twist_from_two_observations():
    a = observation(0, (0.4, 0.0, 0.3))
    angle = 0.1
    b = Observation(
        time_s=0.1,
        joint_positions=np.zeros(7),
        joint_velocities=np.zeros(7),
        ee_position_base=np.array([0.41, 0.0, 0.3]),
        ee_quat_base=np.array([np.cos(angle / 2), 0, 0, np.sin(angle / 2)]),
        gripper_width=0.08,
    )
    np.testing.assert_allclose(observed_twist_base(a, b), [0.1, 0, 0, 0, 0, 1.0], atol=1e-9)


def test_no_correction_is_said_for_a_motion_no_correction_can_express():
    pitch_only = np.array([0.0, 0.0, 0.0, 0.0, 0.4, 0.0])  # wrist pitch: no pure correction names it
    user = make_user("lilac", FixedPlan(pitch_only))
    utterances = [user.poll(observation(step), X_AND_Z).utterance for step in range(30)]
    assert user.corrections == 0 and user.restatements == 1  # only the instruction, said twice
    assert sum(u is not None for u in utterances) == 2


def test_misunderstood_ambiguous_instruction_is_restated_specifically_once():
    plan = FixedPlan(0.08 * correction_twist_base("left"))
    user = make_user("lilac", plan, ambiguous=True)
    utterances = [user.poll(observation(step), X_AND_Z).utterance for step in range(60)]
    spoken = [(step, text) for step, text in enumerate(utterances) if text is not None]
    assert spoken[0] == (0, spoken[0][1]) and spoken[0][1] in VOCABULARY.ambiguous["pick-banana"]
    # watched for 1.5 s after speaking (steps 1..15), then restated
    assert spoken[1][0] == JUDGE_STEPS and spoken[1][1] in VOCABULARY.phrasings["pick-banana"]
    assert user.restatements == 1
    assert any("restated the instruction (misunderstood)" in text for _, text in user.events)
    # after the second judging window the user corrects instead of restating again
    assert user.corrections >= 1 and spoken[2][1] in VOCABULARY.phrasings["left"]


def test_user_gives_up_a_stalled_trial_but_not_a_moving_one():
    stalled = make_user("nolang", FixedPlan(0.08 * correction_twist_base("left")))
    presses = [stalled.poll(observation(step), X_AND_Z).stop for step in range(120)]
    assert presses.index(True) == 99 and stalled.gave_up  # 10 s of no progress
    assert any(text.startswith("gave up") for _, text in stalled.events)
    moving = make_user("nolang", FixedPlan(0.08 * correction_twist_base("forward")))
    assert not any(moving.poll(observation(step), X_AND_Z).stop for step in range(120)) and not moving.gave_up


def _user_correcting_left():
    """A LILAC user whose instruction worked (judged) and who has just said "left"; returns (user, text, step)."""
    plan = FixedPlan(0.08 * correction_twist_base("forward"))
    user = make_user("lilac", plan)
    user.poll(observation(0), None)
    for step in range(1, 1 + JUDGE_STEPS):
        user.poll(observation(step), X_AND_Z)
    plan.twist = 0.08 * correction_twist_base("left")
    for step in range(16, 24):
        said = user.poll(observation(step), X_AND_Z).utterance
    assert said in VOCABULARY.phrasings["left"] and user.correction_active
    return user, said, 24


def test_a_correction_the_display_never_shows_is_rephrased_once_then_dropped():
    user, said, step = _user_correcting_left()
    utterances = [user.poll(observation(step + k), X_AND_Z).utterance for k in range(12)]  # still the instruction's space
    assert [k for k, text in enumerate(utterances) if text is not None] == [4]  # 0.5 s after saying it
    assert utterances[4] in VOCABULARY.phrasings["left"] and utterances[4] != said
    assert not user.correction_active and user.corrections == 1
    assert any("dropped the correction (left: not understood)" in text for _, text in user.events)


def test_a_correction_the_display_shows_is_not_rephrased():
    user, said, step = _user_correcting_left()
    shown = space([0, 0.1, 0, 0, 0, 0], [0, 0, 0.1, 0, 0, 0], utterance=said, kind="correction")
    assert all(user.poll(observation(step + k), shown).utterance is None for k in range(20))
    assert user.correction_active
