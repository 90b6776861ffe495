"""Every registered env replays the same episode after ``reset(seed=s)``, on the same instance and on a new one."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import sb3_hits_envs

STEPS = 30
NEEDS = {"BallInCup-v1": "dm_control", "PlatformsBox2D-v1": "Box2D", "Tennis2DBox2D-v1": "Box2D"}


def episode(env: gym.Env, seed: int, actions: list[np.ndarray]) -> list[np.ndarray]:
    """Every observation entry and reward of an episode of ``actions`` (cut at its end), one array per step."""
    observation, _ = env.reset(seed=seed)
    steps = [np.concatenate([np.ravel(value) for value in observation.values()])]
    for action in actions:
        observation, reward, terminated, truncated, _ = env.step(action)
        steps.append(np.concatenate([*(np.ravel(value) for value in observation.values()), [reward]]))
        if terminated or truncated:
            break
    return steps


@pytest.mark.parametrize("env_id", sb3_hits_envs.ENV_IDS)
def test_the_same_seed_gives_the_same_episode_on_the_same_and_on_a_new_instance(env_id: str) -> None:
    if env_id in NEEDS:
        pytest.importorskip(NEEDS[env_id])
    env = gym.make(env_id)
    rng = np.random.default_rng(0)
    space = env.action_space
    actions = [rng.uniform(space.low, space.high).astype(space.dtype) for _ in range(STEPS)]
    first = episode(env, 3, actions)
    episode(env, 7, actions[::-1])  # another episode in between leaves its state behind
    again = episode(env, 3, actions)
    fresh = episode(gym.make(env_id), 3, actions)
    assert len(first) == len(again) == len(fresh) > 1
    for step, (values, same_instance, new_instance) in enumerate(zip(first, again, fresh)):
        np.testing.assert_array_equal(values, same_instance, err_msg=f"{env_id}, same instance, step {step}")
        np.testing.assert_array_equal(values, new_instance, err_msg=f"{env_id}, new instance, step {step}")
