import numpy as np
import pytest

from lilac_robot import intents


def test_alpha_labels_follow_the_kind_of_intent():
    assert {intents.alpha_label(t) for t in intents.TASK_IDS} == {1.0}
    assert {intents.alpha_label(c) for c in intents.CORRECTION_IDS} == {0.0}
    assert {intents.alpha_label(c) for c in intents.IN_BETWEEN_IDS} == {0.5}


def test_unknown_intent_names_the_valid_ids():
    with pytest.raises(KeyError, match="pick-banana"):
        intents.intent_kind("fly-away")


def test_opposite_corrections_are_opposite_unit_twists():
    for a, b in [("left", "right"), ("forward", "backward"), ("up", "down"), ("twist-left", "twist-right")]:
        ta, tb = intents.correction_twist_base(a), intents.correction_twist_base(b)
        assert np.linalg.norm(ta) == pytest.approx(1.0)
        np.testing.assert_allclose(ta, -tb)


def test_user_left_is_base_plus_y_for_the_documented_viewpoint():
    np.testing.assert_allclose(intents.correction_twist_base("left")[:3], [0, 1, 0])
