import numpy as np
import pytest
from gymnasium import spaces

from sb3_hits import SubgoalSpec


def platforms_like_spec() -> SubgoalSpec:
    box = spaces.Box(-1.0, 1.0, shape=(4,))
    return SubgoalSpec(box, thresholds=[0.05, 0.2], groups=[[0, 1], [2, 3]], indices=[0, 1, 2, 3])


def test_group_criterion_uses_l2_within_groups():
    spec = platforms_like_spec()
    goal = np.zeros(4)
    # Position off by (0.03, 0.03): L2 = 0.0424 < 0.05 although the components add up to 0.06.
    assert spec.is_achieved(np.array([0.03, 0.03, 0.0, 0.0]), goal)
    # Position off by (0.04, 0.04): L2 = 0.0566 > 0.05.
    assert not spec.is_achieved(np.array([0.04, 0.04, 0.0, 0.0]), goal)
    # Velocity off by (0.12, 0.16): L2 = 0.2, not strictly below the threshold.
    assert not spec.is_achieved(np.array([0.0, 0.0, 0.12, 0.16]), goal)
    np.testing.assert_allclose(spec.distances(np.array([0.03, 0.04, 0.3, 0.4]), goal), [0.05, 0.5])


def test_batched_achievement_and_f_g():
    spec = platforms_like_spec()
    observations = np.arange(12, dtype=np.float32).reshape(2, 6) / 10
    np.testing.assert_allclose(spec.achieved_subgoal(observations), observations[:, :4])
    achieved = spec.is_achieved(observations[:, :4], np.array([[0.0, 0.1, 0.2, 0.3], [0.0, 0.0, 0.0, 0.0]]))
    np.testing.assert_array_equal(achieved, [True, False])


def test_scale_round_trip():
    spec = SubgoalSpec(spaces.Box(np.array([0.0, -2.0]), np.array([4.0, 2.0])), thresholds=0.1, indices=[0, 1])
    np.testing.assert_allclose(spec.scale(np.array([1.0, 1.0])), [-0.5, 0.5])
    np.testing.assert_allclose(spec.unscale(np.array([-0.5, 0.5])), [1.0, 1.0])


def test_wrong_threshold_shape_names_the_groups():
    with pytest.raises(ValueError, match="one value per group"):
        SubgoalSpec(
            spaces.Box(-1, 1, shape=(4,)), thresholds=[0.1, 0.2, 0.3], groups=[[0, 1], [2, 3]], indices=[0, 1, 2, 3]
        )


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(thresholds=0.1), "exactly one of `indices`"),
        (dict(thresholds=0.1, indices=[0]), "must select 2 entries"),
        (dict(thresholds=0.1, indices=[0, 1], groups=[[0]]), "cover each"),
        (dict(thresholds=-0.1, indices=[0, 1]), "positive"),
    ],
)
def test_bad_specs(kwargs, message):
    with pytest.raises(ValueError, match=message):
        SubgoalSpec(spaces.Box(-1, 1, shape=(2,)), **kwargs)


def test_unbounded_space_is_rejected():
    with pytest.raises(ValueError, match="finite bounds"):
        SubgoalSpec(spaces.Box(-np.inf, np.inf, shape=(2,)), thresholds=0.1, indices=[0, 1])
