"""Tests of BallInCup-v1 (SPEC §3.4, "BallInCup")."""

from __future__ import annotations

from typing import Any

import pytest

# The env modules choose MuJoCo's headless OpenGL backend, so import them before anything imports mujoco.
import sb3_hits_envs.mujoco.mujoco_env  # isort: skip

pytest.importorskip("dm_control")

from sb3_hits_envs.mujoco.ball_in_cup import CUP_INDICES, BallInCupEnv  # isort: skip

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_hits_envs  # noqa: F401  (registers the env ids)


def catch_controller(observation: np.ndarray) -> np.ndarray:
    """
    Scripted controller (tests only): keep the cup under the ball. The x motor (gear 5) works against the
    mount's spring (stiffness 20), so u = 4·x holds the cup at x; a PD term on the ball's offset is added.

    :param observation: the env's flat observation
    :return: cup motor controls
    """
    cup_x, _, ball_x, _, cup_vx, *_ = (float(value) for value in observation)
    return np.clip(np.array([4.0 * ball_x + 8.0 * (ball_x - cup_x) - cup_vx, 0.0], dtype=np.float32), -1.0, 1.0)


def test_check_env() -> None:
    env = gym.make("BallInCup-v1")
    gym_check_env(env.unwrapped)
    # SB3's checker calls env.compute_reward directly, which Gymnasium 1.x wrappers no longer forward.
    sb3_check_env(env.unwrapped)
    assert env.spec is not None and env.spec.max_episode_steps == 1000
    assert env.unwrapped.dt == pytest.approx(0.02)


def test_reward_and_observation_are_dm_controls() -> None:
    """Step for step, the reward equals dm_control's task reward and the observation its position + velocity."""
    env = BallInCupEnv()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    total = 0.0
    for _ in range(400):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1.0, 1.0, size=2).astype(np.float32))
        assert reward == env._task.get_reward(env._physics)
        assert info["is_success"] == (reward == 1.0)
        assert not terminated and not truncated
        dm_observation = env._task.get_observation(env._physics)
        np.testing.assert_allclose(
            obs["observation"], np.concatenate([dm_observation["position"], dm_observation["velocity"]]), rtol=1e-6
        )
        assert reward == env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        total += reward
    assert total > 0  # seed 0: the ball drops into the cup


def test_compute_reward_batch() -> None:
    env = BallInCupEnv()
    achieved = np.array([[0.0, 0.0], [0.024, -0.024], [0.026, 0.0], [0.0, -0.03], [0.1, 0.3]], dtype=np.float32)
    desired = np.zeros_like(achieved)
    np.testing.assert_array_equal(env.compute_reward(achieved, desired, None), [1, 1, 0, 0, 0])
    assert env.compute_reward(np.array([0.01, 0.01]), np.zeros(2), {}) == 1.0
    assert env.compute_reward(np.array([0.01, 0.2]), np.zeros(2), {}) == 0.0


def test_seeding_gives_identical_trajectories() -> None:
    def rollout(seed: int) -> np.ndarray:
        env = gym.make("BallInCup-v1")
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(seed)
        trajectory = [obs["observation"]]
        for _ in range(50):
            obs, *_ = env.step(env.action_space.sample())
            trajectory.append(obs["observation"])
        return np.array(trajectory)

    np.testing.assert_array_equal(rollout(1), rollout(1))
    assert not np.array_equal(rollout(1), rollout(2))


def test_reset_distribution() -> None:
    env = BallInCupEnv()
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        cup_x, cup_z, ball_x, ball_z = obs["observation"][:4]
        assert cup_x == 0.0 and cup_z == 0.0 and np.all(obs["observation"][4:] == 0.0)
        assert -0.2 <= ball_x <= 0.2 and 0.2 <= ball_z <= 0.5
        np.testing.assert_array_equal(obs["desired_goal"], [0.0, 0.0])


def test_subgoal_spec() -> None:
    env = BallInCupEnv()
    spec = env.subgoal_spec
    spec.check_observation_space(env.observation_space)
    np.testing.assert_allclose(spec.space.low, [-0.25, -0.28, -3.0, -3.0])
    np.testing.assert_allclose(spec.space.high, [0.25, 0.189, 3.0, 3.0], rtol=1e-6)
    assert spec.groups == [[0], [1], [2], [3]]
    assert spec.thresholds.shape == (4,)
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(env.action_space.sample())
    achieved = spec.achieved_subgoal(obs["observation"])
    assert achieved.shape == (4,)
    np.testing.assert_allclose(achieved, obs["observation"][list(CUP_INDICES)])
    np.testing.assert_allclose(achieved, np.concatenate([env.data.qpos[:2], env.data.qvel[:2]]), rtol=1e-6)
    np.testing.assert_allclose(spec.low_observation(obs["observation"]), achieved)
    custom = BallInCupEnv(subgoal_thresholds=(0.05, 0.05, 0.5, 0.5))
    np.testing.assert_allclose(custom.subgoal_spec.thresholds, [0.05, 0.05, 0.5, 0.5])


def test_scripted_catch() -> None:
    """Keeping the cup under the ball catches balls that start above the cup and would miss it otherwise."""
    env = gym.make("BallInCup-v1")

    def episode_return(seed: int, controller: Any) -> float:
        obs, _ = env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(controller(obs["observation"]))
            total += reward
            done = terminated or truncated
        return total

    seeds = (14, 31, 45)  # the ball starts above the cup but off to the side
    caught = [episode_return(seed, catch_controller) for seed in seeds]
    dropped = [episode_return(seed, lambda _: np.zeros(2, dtype=np.float32)) for seed in seeds]
    # Measured: 875, 924, 990 with the controller; 0, 0, 0 with zero controls. (Over seeds 0–59 the controller
    # averages 257, zero controls 181: a ball that starts below the cup needs a swing-up, which it lacks.)
    assert min(caught) > 800
    assert max(dropped) == 0.0


def test_rgb_array_frame_with_subgoal() -> None:
    env = BallInCupEnv(render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    try:
        plain = env.render()
    except RuntimeError as error:
        pytest.skip(f"no headless OpenGL backend for MuJoCo: {error}")
    assert plain.shape == (120, 160, 3) and plain.dtype == np.uint8
    env.show_subgoal(np.array([0.1, 0.05, 1.0, 0.5]), delta_t=6)
    with_subgoal = env.render()
    assert with_subgoal.shape == (120, 160, 3)
    assert np.abs(with_subgoal.astype(int) - plain.astype(int)).sum() > 0
    env.close()
