"""Tests of PendulumHAC-v1 (SPEC §3.4, "Pendulum")."""

from __future__ import annotations

# The env modules choose MuJoCo's headless OpenGL backend, so import them before anything imports mujoco.
from sb3_hits_envs.mujoco.pendulum import GOAL_THRESHOLDS, PendulumHACEnv, pendulum_achieved_subgoal  # isort: skip

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_hits_envs  # noqa: F401  (registers the env ids)

GRAVITY_TORQUE = 1.0 * 9.81 * 0.5  # m g l of the point mass on the 0.5 m pole
INERTIA = 1.0 * 0.5**2  # m l², the pole is massless


def swing_up_controller(observation: np.ndarray) -> np.ndarray:
    """
    Scripted controller (tests only): pump energy towards that of the upright pendulum at rest, then balance
    with PD once the pole is near upright and slow.

    :param observation: ``[cos θ, sin θ, θ̇]``
    :return: torque
    """
    cos_angle, sin_angle, speed = (float(value) for value in observation)
    angle = np.arctan2(sin_angle, cos_angle)
    if cos_angle > np.cos(0.6) and abs(speed) < 4.0:
        torque = -12.0 * angle - 1.5 * speed
    else:
        # dE/dt = θ̇ (u - b θ̇) for E = ½ I θ̇² + m g l cos θ: push along θ̇ while energy is missing.
        energy = 0.5 * INERTIA * speed**2 + GRAVITY_TORQUE * cos_angle
        torque = 5.0 * (GRAVITY_TORQUE - energy) * speed if abs(speed) > 1e-2 else 2.0
    return np.array([np.clip(torque, -2.0, 2.0)], dtype=np.float32)


def test_check_env() -> None:
    env = gym.make("PendulumHAC-v1")
    gym_check_env(env.unwrapped)
    # SB3's checker calls env.compute_reward directly, which Gymnasium 1.x wrappers no longer forward.
    sb3_check_env(env.unwrapped)
    assert env.spec is not None and env.spec.max_episode_steps == 1000
    assert env.unwrapped.dt == pytest.approx(0.02)
    np.testing.assert_array_equal(env.action_space.low, [-2.0])
    np.testing.assert_array_equal(env.action_space.high, [2.0])


def test_model_matches_spec() -> None:
    env = PendulumHACEnv()
    model = env.model
    assert model.opt.timestep == pytest.approx(0.002)
    assert env.frame_skip == 10
    assert model.dof_damping[0] == pytest.approx(0.1)
    np.testing.assert_allclose(model.jnt_axis[0], [0.0, 1.0, 0.0])
    # Point mass 1 at the tip of a massless 0.5 m pole: inertia about the hinge m l² = 0.25.
    assert model.body_mass.sum() == pytest.approx(1.0)
    env._set_state(np.array([0.0]), np.array([0.0]))
    assert env.data.xipos[1] == pytest.approx([0.0, 0.0, 0.5])
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT  # contacts are off
    assert model.actuator_gear[0, 0] == 1.0
    np.testing.assert_array_equal(model.actuator_ctrlrange[0], [-2.0, 2.0])


def test_dynamics_by_hand() -> None:
    env = PendulumHACEnv()
    env.reset(seed=0)
    # Gravity tips the pole away from upright: θ̈ = m g l sin θ / (m l²).
    env._set_state(np.array([0.3]), np.array([0.0]))
    assert env.data.qacc[0] == pytest.approx(GRAVITY_TORQUE * np.sin(0.3) / INERTIA, rel=1e-4)
    # Torque and damping: without gravity, θ̇ → u/b with time constant I/b = 2.5 s.
    env.model.opt.gravity[:] = 0.0
    env._set_state(np.array([0.0]), np.array([0.0]))
    for _ in range(50):  # 1 s
        env.step(np.array([2.0], dtype=np.float32))
    assert env.data.qvel[0] == pytest.approx(20.0 * (1.0 - np.exp(-0.4)), rel=1e-2)
    # Small oscillations about the bottom have the period 2π sqrt(I / (m g l)) ≈ 1.419 s.
    env.model.opt.gravity[:] = [0.0, 0.0, -9.81]
    env._set_state(np.array([np.pi - 0.05]), np.array([0.0]))
    signs = []
    for _ in range(200):
        obs, *_ = env.step(np.array([0.0], dtype=np.float32))
        signs.append(np.sign(obs["observation"][1]))
    crossings = np.flatnonzero(np.diff(signs) != 0)
    period = 2.0 * np.mean(np.diff(crossings)) * env.dt
    assert period == pytest.approx(2.0 * np.pi * np.sqrt(INERTIA / GRAVITY_TORQUE), rel=0.03)


def test_reset_distribution_and_goals() -> None:
    env = PendulumHACEnv()
    angles, goals = [], []
    for seed in range(200):
        obs, info = env.reset(seed=seed)
        angles.append(env.data.qpos[0])
        assert abs(env.data.qvel[0]) <= 0.05
        goals.append(obs["desired_goal"])
        assert not info["is_success"]
    angles, goals = np.array(angles), np.array(goals)
    assert angles.min() >= np.pi / 4 and angles.max() <= 7 * np.pi / 4
    assert np.all(np.abs(goals[:, 0]) <= np.deg2rad(16.0) + 1e-6) and np.all(np.abs(goals[:, 1]) <= 0.6 + 1e-6)
    assert goals.std(axis=0).min() > 0.1
    eval_env = PendulumHACEnv(eval_goal=True)
    for seed in range(5):
        obs, _ = eval_env.reset(seed=seed)
        np.testing.assert_array_equal(obs["desired_goal"], [0.0, 0.0])
    obs, _ = env.reset(seed=0, options={"goal": [0.1, -0.2]})
    np.testing.assert_allclose(obs["desired_goal"], [0.1, -0.2], rtol=1e-6)


def test_observation_and_achieved_goal() -> None:
    env = PendulumHACEnv()
    env.reset(seed=0)
    env._set_state(np.array([2 * np.pi + 3.0]), np.array([-20.0]))  # wound up once, spinning fast
    obs = env._get_obs()
    np.testing.assert_allclose(obs["observation"], [np.cos(3.0), np.sin(3.0), -20.0], rtol=1e-5)
    np.testing.assert_allclose(obs["achieved_goal"], [3.0, -15.0], rtol=1e-5)
    assert env.observation_space.contains(obs)


def test_compute_reward_batch() -> None:
    env = PendulumHACEnv()
    achieved = np.array(
        [
            [0.0, 0.0],  # at the goal
            [0.16, 0.59],  # both inside
            [0.17, 0.0],  # angle just outside 0.1658
            [0.0, 0.61],  # velocity just outside 0.6
            [np.pi - 0.05, 0.0],  # against a goal near -π: inside once the difference is wrapped
            [3.0, 14.0],
        ],
        dtype=np.float32,
    )
    desired = np.array([[0.0, 0.0]] * 4 + [[-np.pi + 0.05, 0.0], [0.0, 0.0]], dtype=np.float32)
    np.testing.assert_array_equal(env.compute_reward(achieved, desired, None), [0, 0, -1, -1, 0, -1])
    assert env.compute_reward(np.array([0.1, 0.1]), np.zeros(2), {}) == 0.0
    assert env.compute_reward(np.array([0.1, -0.7]), np.zeros(2), {}) == -1.0
    # The batched form also accepts an array of infos, as HER passes it.
    rewards = env.compute_reward(achieved[:2], desired[:2], np.array([{}, {}]))
    assert rewards.shape == (2,)


def test_step_reward_termination() -> None:
    env = PendulumHACEnv()
    env.reset(seed=0, options={"goal": [0.0, 0.0]})
    env._set_state(np.array([0.05]), np.array([0.1]))
    obs, reward, terminated, truncated, info = env.step(np.array([-2.0], dtype=np.float32))
    assert (reward, terminated, truncated, info["is_success"]) == (0.0, True, False, True)
    env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(np.array([0.0], dtype=np.float32))
    assert (reward, terminated, truncated, info["is_success"]) == (-1.0, False, False, False)
    assert reward == env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)


def test_seeding_gives_identical_trajectories() -> None:
    def rollout(seed: int) -> np.ndarray:
        env = gym.make("PendulumHAC-v1")
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(seed)
        trajectory = [np.concatenate([obs["observation"], obs["desired_goal"]])]
        for _ in range(50):
            obs, *_ = env.step(env.action_space.sample())
            trajectory.append(np.concatenate([obs["observation"], obs["desired_goal"]]))
        return np.array(trajectory)

    np.testing.assert_array_equal(rollout(7), rollout(7))
    assert not np.array_equal(rollout(7), rollout(8))


def test_subgoal_spec() -> None:
    env = PendulumHACEnv()
    spec = env.subgoal_spec
    spec.check_observation_space(env.observation_space)
    np.testing.assert_allclose(spec.thresholds, [0.1658, 0.6])
    np.testing.assert_allclose(GOAL_THRESHOLDS, [0.1658, 0.6])
    assert spec.groups == [[0], [1]]
    np.testing.assert_allclose(spec.space.low, [-np.pi, -15.0], rtol=1e-6)
    np.testing.assert_allclose(spec.space.high, [np.pi, 15.0], rtol=1e-6)
    obs, _ = env.reset(seed=3)
    for _ in range(20):
        obs, *_ = env.step(env.action_space.sample())
        achieved = spec.achieved_subgoal(obs["observation"])
        assert achieved.shape == (2,) and achieved.dtype == np.float32
        assert spec.space.contains(achieved)
        # f_G of the observation equals the achieved goal.
        np.testing.assert_allclose(achieved, obs["achieved_goal"], atol=1e-5)
    batch = np.array([[1.0, 0.0, 30.0], [-1.0, 0.0, -1.0], [0.0, -1.0, 0.5]], dtype=np.float32)
    np.testing.assert_allclose(pendulum_achieved_subgoal(batch), [[0.0, 15.0], [np.pi, -1.0], [-np.pi / 2, 0.5]])
    assert spec.is_achieved(np.array([0.1, 0.5]), np.array([0.0, 0.0]))
    assert not spec.is_achieved(np.array([0.2, 0.0]), np.array([0.0, 0.0]))


def test_scripted_swing_up_reaches_upright_and_balances() -> None:
    """Energy pumping then PD swings the pendulum up to the evaluation goal (0, 0) from random starts."""
    env = gym.make("PendulumHAC-v1", eval_goal=True)
    successes, steps_needed = 0, []
    for seed in range(10):
        obs, _ = env.reset(seed=seed)
        steps, terminated, truncated = 0, False, False
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = env.step(swing_up_controller(obs["observation"]))
            steps += 1
        if info["is_success"]:
            successes += 1
            steps_needed.append(steps)
            # Past the episode's end, the same controller keeps the pendulum upright: the torque limit suffices.
            for _ in range(100):
                obs, *_ = env.unwrapped.step(swing_up_controller(obs["observation"]))
            assert abs(obs["achieved_goal"][0]) < 0.1658 and abs(obs["achieved_goal"][1]) < 0.6
    # Measured: 10 / 10 within 60–160 steps (the torque limit 2 < m g l forces one or more swings).
    assert successes >= 8, f"swing-up succeeded in {successes} / 10 episodes"
    assert min(steps_needed) > 20


def test_rgb_array_frame_with_subgoal() -> None:
    env = PendulumHACEnv(render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    try:
        plain = env.render()
    except RuntimeError as error:
        pytest.skip(f"no headless OpenGL backend for MuJoCo: {error}")
    assert plain.shape == (120, 160, 3) and plain.dtype == np.uint8
    env.show_subgoal(np.array([0.5, 3.0]), delta_t=10)
    with_subgoal = env.render()
    assert with_subgoal.shape == (120, 160, 3)
    assert np.abs(with_subgoal.astype(int) - plain.astype(int)).sum() > 0  # ghost and time bar are drawn
    env.close()
