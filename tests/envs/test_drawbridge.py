"""Tests of Drawbridge-v1 (SPEC §3.2)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_hits_envs  # noqa: F401  (registers the env ids)
from sb3_hits_envs.drawbridge.drawbridge import DrawbridgeEnv, bridge_angle


def _episode_return(env: DrawbridgeEnv, unfurl_from: int, horizon: int = 1000) -> tuple[float, bool]:
    """Keep the sails furled (action -1) for ``unfurl_from`` steps, then unfurl them fully (action +1)."""
    env.reset(seed=0)
    total = 0.0
    for step in range(horizon):
        _, reward, terminated, _, info = env.step(np.array([1.0 if step >= unfurl_from else -1.0], dtype=np.float32))
        total += reward
        if terminated:
            return total, bool(info["is_success"])
    return total, False


def test_check_env() -> None:
    env = gym.make("Drawbridge-v1")
    gym_check_env(env.unwrapped)
    # SB3's checker calls env.compute_reward directly, which Gymnasium 1.x wrappers no longer forward.
    sb3_check_env(env.unwrapped)
    assert env.spec is not None and env.spec.max_episode_steps == 1000


def test_compute_reward_batch() -> None:
    env = DrawbridgeEnv()
    achieved = np.array([[0.8], [0.72], [0.69], [0.9], [0.95], [-1.0]], dtype=np.float32)
    desired = np.full_like(achieved, 0.8)
    np.testing.assert_array_equal(env.compute_reward(achieved, desired, None), [0.0, 0.0, -1.0, 0.0, -1.0, -1.0])
    assert env.compute_reward(np.array([0.75]), np.array([0.8]), None) == 0.0
    assert env.compute_reward(np.array([0.0]), np.array([0.8]), None) == -1.0


def test_dynamics_by_hand() -> None:
    env = DrawbridgeEnv()
    obs, _ = env.reset(seed=3)
    np.testing.assert_allclose(obs["observation"], [-1.0, 0.0, -1.0, -1.0])
    np.testing.assert_array_equal(obs["desired_goal"], np.array([0.8], dtype=np.float32))
    obs, reward, terminated, truncated, _ = env.step(np.array([1.0], dtype=np.float32))
    # sails = 0.03; pos = 0 + 0 (old velocity); vel = 1e-4 · 0.03.
    np.testing.assert_allclose(obs["observation"], [-1.0, 3e-6 / 0.03, 2 * 0.03 - 1, 2 / 1000 - 1], atol=1e-6)
    assert (reward, terminated, truncated) == (-1.0, False, False)
    obs, *_ = env.step(np.array([0.5], dtype=np.float32))
    np.testing.assert_allclose(obs["observation"][:3], [2 * 3e-6 / 10 - 1, 7.5e-6 / 0.03, 2 * 0.045 - 1], atol=1e-6)
    # Bridge schedule: closed until step 500, passable from step 563, fully open at step 725.
    assert bridge_angle(500) == 0.0
    assert bridge_angle(562) > -25.0 >= bridge_angle(563)
    assert bridge_angle(725) == -90.0 == bridge_angle(900)


def test_collision_with_closed_bridge() -> None:
    env = DrawbridgeEnv()
    env.reset(seed=0)
    env._pos, env._vel, env._sails = 4.29, 0.02, 1.0
    obs, *_ = env.step(np.array([1.0], dtype=np.float32))
    assert obs["observation"][1] < 0.0  # bounced back: vel = -0.1 · (0.02 + 1e-4)
    np.testing.assert_allclose(obs["observation"][1], -0.1 * 0.0201 / 0.03, rtol=1e-5)
    env._step_count = 563
    env._pos, env._vel = 4.29, 0.02
    obs, *_ = env.step(np.array([1.0], dtype=np.float32))
    assert obs["observation"][1] > 0.0  # bridge passable: no collision


def test_same_seed_same_trajectory() -> None:
    def rollout(seed: int) -> np.ndarray:
        env = gym.make("Drawbridge-v1")
        env.action_space.seed(seed)
        obs, _ = env.reset(seed=seed)
        observations = [obs["observation"]]
        for _ in range(300):
            obs, *_ = env.step(env.action_space.sample())
            observations.append(obs["observation"])
        return np.array(observations)

    np.testing.assert_array_equal(rollout(7), rollout(7))


def test_subgoal_spec() -> None:
    env = DrawbridgeEnv()
    spec = env.subgoal_spec
    spec.check_observation_space(env.observation_space)
    obs, _ = env.reset(seed=0)
    achieved = spec.achieved_subgoal(obs["observation"])
    assert achieved.shape == spec.space.shape == (3,)
    np.testing.assert_array_equal(achieved, obs["observation"][:3])
    np.testing.assert_allclose(spec.thresholds, [0.05, 0.2, 0.1])
    assert spec.groups == [[0], [1], [2]]
    np.testing.assert_array_equal(spec.space.low, -1.0)
    np.testing.assert_array_equal(spec.space.high, 1.0)
    np.testing.assert_array_equal(spec.low_observation(obs["observation"]), obs["observation"])


def test_unfurl_at_once_policy() -> None:
    """SPEC: the greedy "unfurl at once" policy (what SAC+HER learns) gets a return of about -853."""
    env = DrawbridgeEnv()
    total, success = _episode_return(env, unfurl_from=0)
    print(f"unfurl at once: return {total}")
    assert success
    assert total == -853.0  # the exact value of these deterministic dynamics; SPEC: ≈ -853


def test_wait_then_unfurl_solves_faster() -> None:
    """A scripted wait-then-unfurl policy, best over the waiting time, beats the greedy one clearly."""
    env = DrawbridgeEnv()
    results = {start: _episode_return(env, unfurl_from=start) for start in range(0, 420, 2)}
    best_start = max(results, key=lambda start: results[start][0])
    # Refine around the best even start.
    for start in (best_start - 1, best_start + 1):
        results[start] = _episode_return(env, unfurl_from=start)
    best_start = max(results, key=lambda start: results[start][0])
    best_return, success = results[best_start]
    print(f"wait {best_start} steps, then unfurl: return {best_return} (SPEC's HiTS reference ≈ -745)")
    assert success
    assert best_return == -703.0 and best_start == 254
    # Waiting one step too little hits the closed bridge and loses more than a hundred steps.
    assert results[best_start - 1][0] < -850.0


@pytest.mark.parametrize("timed", [False, True])
def test_render_rgb_array(timed: bool) -> None:
    env = DrawbridgeEnv(render_mode="rgb_array")
    env.reset(seed=0)
    env.show_subgoal(np.array([0.0, 0.5, 1.0], dtype=np.float32), 30.0 if timed else None)
    for _ in range(3):
        env.step(np.array([1.0], dtype=np.float32))
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8
    assert frame.shape == (200, 600, 3)
    assert env._shown_subgoal_time_left == (27.0 if timed else None)
    env.close()
