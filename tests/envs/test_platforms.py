"""Tests of Platforms-v1 and PlatformsTime-v1 (SPEC §3.1)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_hits_envs  # noqa: F401  (registers the env ids)
from sb3_hits_envs.platforms.platforms import (
    TRIGGER_ACTIVE_STEPS,
    PlatformsEnv,
    PlatformsTimeEnv,
    platform0_y,
    platform1_y,
)
from sb3_hits_envs.platforms.scripted import ScriptedController

ENV_IDS = ["Platforms-v1", "PlatformsTime-v1"]


def _run_controller(env: gym.Env, seed: int) -> tuple[bool, int, list[str]]:
    obs, _ = env.reset(seed=seed)
    controller = ScriptedController()
    states = []
    for step in range(500):
        obs, reward, terminated, truncated, info = env.step(controller(obs))
        states.append(controller.state)
        if terminated:
            assert reward == 0.0 and info["is_success"]
            return True, step + 1, states
        assert reward == -1.0
        if truncated:
            break
    return False, len(states), states


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_check_env(env_id: str) -> None:
    env = gym.make(env_id)
    gym_check_env(env.unwrapped)
    # SB3's checker calls env.compute_reward directly, which Gymnasium 1.x wrappers no longer forward.
    sb3_check_env(env.unwrapped)
    assert env.spec is not None and env.spec.max_episode_steps == 500


def test_observation_layout() -> None:
    env = PlatformsEnv()
    obs, _ = env.reset(seed=0)
    o = obs["observation"]
    assert o.shape == (13,) and o.dtype == np.float32
    np.testing.assert_allclose(o[:5], [-0.8, -0.55, 0.0, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(o[5:7], [0.75, platform0_y(0)], atol=1e-6)
    np.testing.assert_allclose(o[8], (platform0_y(1) - platform0_y(0)) * 60.0, rtol=1e-5)
    np.testing.assert_allclose(o[9:13], [0.25, 0.35, 0.0, 0.0], atol=1e-6)
    np.testing.assert_array_equal(obs["achieved_goal"], o[:2])
    assert -0.6 <= obs["desired_goal"][0] <= -0.4 and obs["desired_goal"][1] == np.float32(0.45)
    # The ball rests on the ground (top at -0.6) at its start.
    for _ in range(30):
        obs, *_ = env.step(np.zeros(1, dtype=np.float32))
    assert abs(obs["observation"][1] + 0.55) < 0.006 and abs(obs["observation"][0] + 0.8) < 1e-3

    timed = PlatformsTimeEnv()
    obs, _ = timed.reset(seed=0)
    assert obs["observation"].shape == (14,) and obs["observation"][13] == -1.0
    for _ in range(50):
        obs, *_ = timed.step(np.zeros(1, dtype=np.float32))
    np.testing.assert_allclose(obs["observation"][13], 2 * 50 / 500 - 1, atol=1e-6)


def test_platform_motion_and_trigger() -> None:
    env = PlatformsEnv()
    env.reset(seed=0)
    for step in range(1, 40):
        obs, *_ = env.step(np.zeros(1, dtype=np.float32))
        np.testing.assert_allclose(
            obs["observation"][6], -0.4 + 0.25 * math.sin(3 * step / 60 - 0.8 * math.pi), atol=1e-6
        )
        assert obs["observation"][10] == np.float32(0.35) and not env.trigger_active
    # Put the ball into the trigger: it fires, platform1 runs one cycle of ≈ 188 steps, then rests up again.
    env._ball.position = (0.0, -0.55)
    env._ball.velocity = (0.0, 0.0)
    obs, *_ = env.step(np.zeros(1, dtype=np.float32))
    assert env.trigger_active
    env._ball.position = (-0.8, -0.55)  # out of the trigger, so that it cannot re-fire
    for tau in range(1, TRIGGER_ACTIVE_STEPS):
        obs, *_ = env.step(np.zeros(1, dtype=np.float32))
        np.testing.assert_allclose(obs["observation"][10], 0.1 + 0.25 * math.cos(2 * tau / 60), atol=1e-6)
        assert env.trigger_active
    obs, *_ = env.step(np.zeros(1, dtype=np.float32))
    assert not env.trigger_active and obs["observation"][10] == np.float32(0.35)
    assert TRIGGER_ACTIVE_STEPS == 188
    assert platform1_y(None) == 0.35 and math.isclose(platform1_y(94), 0.1 + 0.25 * math.cos(2 * 94 / 60))
    # Platform tops meet at y = -0.1 at their turning points (the elevator's highest, platform1's lowest).
    assert math.isclose(max(platform0_y(n) for n in range(200)) + 0.05, -0.1, abs_tol=1e-3)
    assert math.isclose(min(platform1_y(n) for n in range(188)) + 0.05, -0.1, abs_tol=1e-3)


@pytest.mark.parametrize(("original", "speed"), [(False, None), (True, 0.75)])
def test_platform1_velocity_true_or_the_originals(original: bool, speed: float | None) -> None:
    env = PlatformsEnv(original_platform1_velocity=original)
    env.reset(seed=0)
    env._ball.position = (0.0, -0.55)  # into the trigger
    env.step(np.zeros(1, dtype=np.float32))
    env._ball.position = (-0.8, -0.55)
    assert env.trigger_active
    for tau in range(1, 60):
        obs, *_ = env.step(np.zeros(1, dtype=np.float32))
        # Positions are exact either way; only the velocity differs.
        np.testing.assert_allclose(obs["observation"][10], 0.1 + 0.25 * math.cos(2 * tau / 60), atol=1e-6)
        if speed is None:  # the finite difference to the next position
            expected = (platform1_y(tau + 1) - platform1_y(tau)) * 60
        else:  # the original's -0.75 sin(2τ dt): 1.5 times the real speed
            expected = -speed * math.sin(2 * tau / 60)
        np.testing.assert_allclose(obs["observation"][12], expected, rtol=1e-5, atol=1e-6)


def test_velocity_clipping() -> None:
    env = PlatformsEnv()
    env.reset(seed=0)
    env._ball.position = (-0.5, -0.2)  # in the air
    env._ball.velocity = (3.0, -2.0)
    env._ball.angular_velocity = -50.0
    obs, *_ = env.step(np.ones(1, dtype=np.float32))
    np.testing.assert_allclose(obs["observation"][2:5], [0.9, -0.9, -19.9 / 20], rtol=1e-6)


def test_compute_reward_batch() -> None:
    env = PlatformsEnv()
    desired = np.array([[-0.5, 0.45]] * 5, dtype=np.float32)
    achieved = np.array([[-0.5, 0.45], [-0.47, 0.42], [-0.5, 0.49], [-0.5, 0.51], [0.0, -0.55]], dtype=np.float32)
    # Distances 0, 0.042, 0.04, 0.06, far away.
    np.testing.assert_array_equal(env.compute_reward(achieved, desired, None), [0.0, 0.0, 0.0, -1.0, -1.0])
    assert env.compute_reward(achieved[0], desired[0], None) == 0.0
    assert env.compute_reward(achieved[4], desired[4], None) == -1.0


@pytest.mark.parametrize("env_class", [PlatformsEnv, PlatformsTimeEnv])
def test_same_seed_same_trajectory(env_class: type[PlatformsEnv]) -> None:
    actions = np.random.default_rng(0).uniform(-1.0, 1.0, size=(200, 1)).astype(np.float32)

    def rollout(env: PlatformsEnv, seed: int) -> np.ndarray:
        obs, _ = env.reset(seed=seed)
        observations = [np.concatenate([obs["observation"], obs["desired_goal"]])]
        for action in actions:
            obs, *_ = env.step(action)
            observations.append(np.concatenate([obs["observation"], obs["desired_goal"]]))
        return np.array(observations)

    env = env_class()
    first = rollout(env, 11)
    np.testing.assert_array_equal(first, rollout(env_class(), 11))
    np.testing.assert_array_equal(first, rollout(env, 11))  # a reset after an episode starts from scratch
    assert not np.array_equal(first[0, -2:], rollout(env, 12)[0, -2:])  # another seed, another goal


def test_subgoal_spec() -> None:
    env = PlatformsEnv()
    spec = env.subgoal_spec
    spec.check_observation_space(env.observation_space)
    obs, _ = env.reset(seed=0)
    achieved = spec.achieved_subgoal(obs["observation"])
    assert achieved.shape == spec.space.shape == (4,)
    np.testing.assert_array_equal(achieved, obs["observation"][:4])
    assert spec.groups == [[0, 1], [2, 3]]
    np.testing.assert_allclose(spec.thresholds, [0.05, 0.2])
    np.testing.assert_allclose(spec.space.low, [-1.0, -1.0, -0.9, -0.9])
    np.testing.assert_allclose(spec.space.high, [1.0, 0.8, 0.9, 0.9])
    assert spec.low_observation_indices is None
    assert spec.is_achieved(achieved, achieved + np.array([0.03, 0.03, 0.1, -0.1], dtype=np.float32))
    assert not spec.is_achieved(achieved, achieved + np.array([0.04, 0.04, 0.0, 0.0], dtype=np.float32))

    timed = PlatformsTimeEnv()
    spec = timed.subgoal_spec
    spec.check_observation_space(timed.observation_space)
    obs, _ = timed.reset(seed=0)
    for _ in range(10):
        obs, *_ = timed.step(np.zeros(1, dtype=np.float32))
    achieved = spec.achieved_subgoal(obs["observation"])
    assert achieved.shape == spec.space.shape == (5,)
    np.testing.assert_array_equal(achieved, obs["observation"][[0, 1, 2, 3, 13]])
    assert spec.groups == [[0, 1], [2, 3], [4]]
    np.testing.assert_allclose(spec.thresholds, [0.05, 0.2, 1.5 * 2 / 500])
    one_step = 2.0 / 500
    for offset, achieved_expected in ((0, True), (1, True), (-1, True), (2, False)):
        subgoal = achieved.copy()
        subgoal[4] += offset * one_step
        assert bool(spec.is_achieved(achieved, subgoal)) is achieved_expected


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_scripted_controller_solves(env_id: str) -> None:
    env = gym.make(env_id)
    results = {seed: _run_controller(env, seed) for seed in range(5)}
    for seed, (success, steps, _) in results.items():
        print(f"{env_id} seed {seed}: success={success} after {steps} steps")
    assert sum(success for success, _, _ in results.values()) == 5
    # The controller went through every stage.
    assert {"approach", "launch", "elevator", "transfer", "platform1", "ledge"} <= set(results[0][2])


def test_mistimed_launch_falls_into_pit() -> None:
    """Launching at the wrong elevator phase drops the ball into the pit, from where it cannot come back."""
    env = PlatformsEnv()
    obs, _ = env.reset(seed=0)
    controller = ScriptedController(launch_phase=0.0)
    for _ in range(500):
        obs, _, terminated, *_ = env.step(controller(obs))
        assert not terminated
    assert obs["observation"][1] < -0.9 and obs["observation"][0] > 0.5


@pytest.mark.parametrize("env_class", [PlatformsEnv, PlatformsTimeEnv])
@pytest.mark.parametrize("timed_subgoal", [False, True])
def test_render_rgb_array(env_class: type[PlatformsEnv], timed_subgoal: bool) -> None:
    env = env_class(render_mode="rgb_array")
    obs, _ = env.reset(seed=0)
    subgoal = env.subgoal_spec.achieved_subgoal(obs["observation"]) + 0.1
    env.show_subgoal(subgoal, 20.0 if timed_subgoal else None)
    env.step(np.ones(1, dtype=np.float32))
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8
    assert frame.shape == (418, 484, 3)
    env.close()
