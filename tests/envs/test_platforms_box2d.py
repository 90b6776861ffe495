"""Tests of PlatformsBox2D-v1, Platforms on the original's Box2D physics."""

from __future__ import annotations

import math
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_hits_envs  # noqa: F401  (registers the env ids)
from sb3_hits_envs.platforms import PlatformsEnv
from sb3_hits_envs.platforms.scripted import ScriptedController

pytest.importorskip("Box2D")
from sb3_hits_envs.platforms.platforms_box2d import PlatformsBox2DEnv

DT = 1.0 / 60.0


def test_check_env_and_same_spaces_as_platforms() -> None:
    env = gym.make("PlatformsBox2D-v1")
    gym_check_env(env.unwrapped)
    sb3_check_env(env.unwrapped)
    assert env.spec is not None and env.spec.max_episode_steps == 500
    reference = PlatformsEnv()
    assert env.observation_space == reference.observation_space
    assert env.action_space == reference.action_space
    np.testing.assert_array_equal(env.unwrapped.subgoal_spec.thresholds, reference.subgoal_spec.thresholds)


def test_elevator_follows_the_original_step() -> None:
    env = PlatformsBox2DEnv()
    obs, _ = env.reset(seed=0)
    # Step 0: sin(-0.8π) = -0.587785, cos(-0.8π) = -0.809017.
    np.testing.assert_allclose(obs["observation"][5:9], [0.75, -0.546946, 0.0, -0.606763], atol=1e-5)
    np.testing.assert_allclose(obs["observation"][9:13], [0.25, 0.35, 0.0, 0.0], atol=1e-6)
    obs, *_ = env.step(np.zeros(1, dtype=np.float32))
    # After the step Box2D has moved the elevator by v·dt: -0.546946 - 0.606763 / 60 = -0.557059.
    np.testing.assert_allclose(obs["observation"][6], -0.557059, atol=1e-5)
    np.testing.assert_allclose(obs["observation"][8], -0.606763, atol=1e-5)


def _steps_until_trigger(env: PlatformsBox2DEnv) -> dict[str, np.ndarray]:
    """Push the ball right until the trigger fires; return the observation of that step."""
    env.reset(seed=0)
    for _ in range(200):
        obs, *_ = env.step(np.ones(1, dtype=np.float32))
        if env.trigger_active:
            return obs
    raise AssertionError("the trigger never fired")


@pytest.mark.parametrize(("original", "speed"), [(True, 0.75), (False, 0.5)])
def test_platform1_cycle_and_its_velocity(original: bool, speed: float) -> None:
    env = PlatformsBox2DEnv(original_platform1_velocity=original)
    _steps_until_trigger(env)
    for elapsed in range(40):
        obs, *_ = env.step(np.zeros(1, dtype=np.float32))
        phase = 2.0 * elapsed * DT
        velocity = -speed * math.sin(phase)
        np.testing.assert_allclose(obs["observation"][12], velocity, atol=1e-5)
        np.testing.assert_allclose(obs["observation"][10], 0.1 + 0.25 * math.cos(phase) + velocity * DT, atol=1e-5)


def test_trigger_stays_active_for_189_steps() -> None:
    env = PlatformsBox2DEnv()
    _steps_until_trigger(env)
    # Roll on to the right wall, out of the trigger, and count the active steps (τ reaches 189 ≥ 188.5).
    active = 0
    while env.trigger_active:
        env.step(np.ones(1, dtype=np.float32))
        active += 1
    assert active == 189


def test_velocity_is_clipped() -> None:
    env = PlatformsBox2DEnv()
    env.reset(seed=0)
    speeds = []
    for _ in range(60):
        obs, *_ = env.step(np.ones(1, dtype=np.float32))
        speeds.append(obs["observation"][2])
    assert max(speeds) == pytest.approx(0.9, abs=1e-6)


def test_same_seed_same_episode() -> None:
    env = PlatformsBox2DEnv()
    actions = np.random.default_rng(3).uniform(-1, 1, size=(120, 1)).astype(np.float32)
    trajectories = []
    for _ in range(2):
        obs, _ = env.reset(seed=5)
        trajectory = [obs["observation"]]
        for action in actions:
            obs, *_ = env.step(action)
            trajectory.append(obs["observation"])
        trajectories.append(np.array(trajectory))
    np.testing.assert_array_equal(trajectories[0], trajectories[1])


def test_reset_after_the_trigger_fired_starts_afresh() -> None:
    env = PlatformsBox2DEnv()
    _steps_until_trigger(env)
    for _ in range(30):  # platform1 is on its way down
        env.step(np.zeros(1, dtype=np.float32))
    obs, _ = env.reset(seed=5)
    assert not env.trigger_active
    np.testing.assert_allclose(obs["observation"][9:13], [0.25, 0.35, 0.0, 0.0], atol=1e-6)
    # The episode after it is the one a fresh env gives, trigger and platform1 cycle included.
    fresh = PlatformsBox2DEnv()
    fresh_obs, _ = fresh.reset(seed=5)
    np.testing.assert_array_equal(obs["observation"], fresh_obs["observation"])
    for _ in range(150):
        obs, *_ = env.step(np.ones(1, dtype=np.float32))
        fresh_obs, *_ = fresh.step(np.ones(1, dtype=np.float32))
        np.testing.assert_array_equal(obs["observation"], fresh_obs["observation"])
    assert env.trigger_active or obs["observation"][10] != np.float32(0.35)  # the cycle ran in both


def test_scripted_controller_solves() -> None:
    env = gym.make("PlatformsBox2D-v1")
    obs, _ = env.reset(seed=0)
    controller = ScriptedController()
    for _ in range(500):
        obs, reward, terminated, truncated, info = env.step(controller(obs))
        if terminated or truncated:
            break
    assert terminated and info["is_success"] and reward == 0.0


def test_render_rgb_array() -> None:
    env = PlatformsBox2DEnv(render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.ones(1, dtype=np.float32))
    frame = env.render()
    assert frame is not None and frame.ndim == 3 and frame.dtype == np.uint8 and frame.std() > 0


def test_missing_box2d_names_the_install(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "Box2D", None)
    with pytest.raises(ImportError, match="pip install box2d"):
        PlatformsBox2DEnv()
