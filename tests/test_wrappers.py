import gymnasium as gym
import numpy as np
import pytest
from dynamic_goal_env import make_gate_env
from gymnasium.utils.env_checker import check_env

from sb3_hits import TimedGoalWrapper
from sb3_hits.buffers import TIME_LEFT_KEY


def test_wrapper_passes_gymnasium_checker():
    check_env(TimedGoalWrapper(make_gate_env(gate=False), delta_t_max=10.0), skip_render_check=True)


def test_wrapper_episode_is_one_timed_subgoal():
    env = TimedGoalWrapper(make_gate_env(gate=False), delta_t_max=10.0)
    observation, _ = env.reset(seed=0, options={"subgoal": [-0.1], "delta_t": 2.5})
    assert observation[TIME_LEFT_KEY][0] == pytest.approx(-0.5)
    rewards, terminations = [], []
    for _ in range(3):  # x: -0.3, -0.2, -0.1
        observation, reward, terminated, truncated, _ = env.step(np.array([1.0], dtype=np.float32))
        rewards.append(reward)
        terminations.append(terminated)
        assert not truncated
    assert rewards == [0.0, 0.0, 1.0] and terminations == [False, False, True]
    np.testing.assert_allclose(observation["achieved_goal"], [-0.1], atol=1e-6)
    # The next episode continues from the env's state with a new timed subgoal.
    observation, _ = env.reset(options={"subgoal": [0.0], "delta_t": 1.0})
    np.testing.assert_allclose(observation["observation"][0], -0.1, atol=1e-6)


def test_wrapper_compute_reward_is_vectorised_over_time():
    env = TimedGoalWrapper(make_gate_env(gate=False), delta_t_max=10.0)
    achieved = np.array([[0.0], [0.0], [0.5]])
    desired = np.array([[0.01], [0.01], [0.0]])
    time_left = np.array([-1.0, -0.8, -1.0])  # due now, 1 step early, due now
    np.testing.assert_array_equal(env.compute_reward(achieved, desired, None, time_left=time_left), [1.0, 0.0, 0.0])


def test_wrapper_rejects_bad_input():
    with pytest.raises(ValueError, match="at least 1"):
        TimedGoalWrapper(make_gate_env(), delta_t_max=0.5)
    with pytest.raises(ValueError, match="goal-based"):
        TimedGoalWrapper(gym.make("Pendulum-v1"), delta_t_max=5.0)
    env = TimedGoalWrapper(make_gate_env(), delta_t_max=5.0)
    with pytest.raises(ValueError, match="delta_t must lie"):
        env.reset(options={"subgoal": [0.0], "delta_t": 7.0})
