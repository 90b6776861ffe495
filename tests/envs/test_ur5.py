"""Tests of UR5Reacher-v1 (SPEC §3.4, "UR5Reacher")."""

from __future__ import annotations

# The env modules choose MuJoCo's headless OpenGL backend, so import them before anything imports mujoco.
from sb3_hits_envs.mujoco.ur5 import (  # isort: skip
    UR5ReacherEnv,
    ur5_achieved_subgoal,
    ur5_goal_is_feasible,
    ur5_joint_heights,
)

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_hits_envs  # noqa: F401  (registers the env ids)
from sb3_hits_envs.mujoco.mujoco_env import wrap_angle

DEG10 = np.deg2rad(10.0)


def pd_controller(env: UR5ReacherEnv, observation: dict[str, np.ndarray]) -> np.ndarray:
    """
    Scripted joint-space controller (tests only): PD on the wrapped angle errors plus gravity compensation.

    The actuators are velocity servos with force ``10·ctrl - 10·q̇``; adding ``q̇`` to the control cancels
    their own velocity term, so the applied force is ``10·(kp·e - kd·q̇) + bias``.

    :param env: the unwrapped env (for the gravity torques ``qfrc_bias``)
    :param observation: the env's observation
    :return: clipped servo controls
    """
    angles, speeds = observation["observation"][:3], observation["observation"][3:]
    error = wrap_angle(observation["desired_goal"] - angles)
    ctrl = 8.0 * error - 0.5 * speeds + speeds + env.data.qfrc_bias / 10.0
    return np.clip(ctrl, env.action_space.low, env.action_space.high).astype(np.float32)


def test_check_env() -> None:
    env = gym.make("UR5Reacher-v1")
    gym_check_env(env.unwrapped)
    # SB3's checker calls env.compute_reward directly, which Gymnasium 1.x wrappers no longer forward.
    sb3_check_env(env.unwrapped)
    assert env.spec is not None and env.spec.max_episode_steps == 600
    assert env.unwrapped.dt == pytest.approx(0.03)
    np.testing.assert_allclose(env.action_space.high, [3.15, 5.0, 3.15], rtol=1e-6)
    np.testing.assert_allclose(env.action_space.low, [-3.15, -5.0, -3.15], rtol=1e-6)


def test_model_matches_spec() -> None:
    env = UR5ReacherEnv()
    model = env.model
    assert model.opt.timestep == pytest.approx(0.002) and env.frame_skip == 15
    np.testing.assert_allclose(model.body_mass[1:], [3.7, 8.393, 2.275])
    np.testing.assert_allclose(model.dof_damping, [10.0, 10.0, 10.0])
    np.testing.assert_allclose(model.actuator_forcerange, [[-150.0, 150.0]] * 3)
    assert not model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    env._set_state(np.zeros(3), np.zeros(3))
    # Joint anchors: shoulder at height 0.089159, lift offset (0, 0.13585, 0), forearm offset (0, -0.1197, 0.425)
    # along the horizontal upper arm.
    np.testing.assert_allclose(env.data.xanchor[0], [0.0, 0.0, 0.089159], atol=1e-6)
    np.testing.assert_allclose(env.data.xanchor[1], [0.0, 0.13585, 0.089159], atol=1e-6)
    np.testing.assert_allclose(env.data.xanchor[2], [0.425, 0.13585 - 0.1197, 0.089159], atol=1e-5)
    np.testing.assert_allclose(env.data.xaxis, [[0, 0, 1], [0, 1, 0], [0, 1, 0]], atol=1e-6)
    # Actuator force = 10·ctrl - 10·q̇.
    env._set_state(np.zeros(3), np.array([0.5, -1.0, 2.0]))
    env.data.ctrl[:] = [1.0, 2.0, -3.0]
    mujoco.mj_forward(model, env.data)
    np.testing.assert_allclose(env.data.qfrc_actuator, [10 * 1.0 - 5.0, 10 * 2.0 + 10.0, -30.0 - 20.0], atol=1e-9)


def test_gravity_and_servo_directions() -> None:
    env = UR5ReacherEnv()
    env.reset(seed=0)
    assert env.data.ncon == 0  # the start pose touches nothing
    # Without control the horizontal arm sags (negative lift angles raise it) until it rests on the floor: the
    # upper arm's capsule (radius 0.045, 0.044 above the floor at the start) stops it near lift 0.1.
    for _ in range(40):
        obs, *_ = env.step(np.zeros(3, dtype=np.float32))
    assert 0.05 < obs["observation"][1] < 0.2
    floor = mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    assert any(floor in (contact.geom1, contact.geom2) for contact in env.data.contact[: env.data.ncon])
    np.testing.assert_allclose(obs["observation"][3:], 0.0, atol=1e-3)  # at rest on it
    # The floor also stops the elbow: driven down at full speed, the forearm pushes the arm up instead of
    # turning through the floor.
    env.reset(seed=0)
    for _ in range(100):
        obs, *_ = env.step(np.array([0.0, 0.0, 3.15], dtype=np.float32))
    assert obs["observation"][2] < np.pi / 2 and obs["observation"][1] < 0.0
    # A positive pan command turns the arm counter-clockwise about z (lifted clear of the floor, whose friction
    # would hold it).
    env.reset(seed=0)
    start = env.data.qpos[0]
    for _ in range(20):
        obs, *_ = env.step(np.array([3.15, -5.0, 0.0], dtype=np.float32))
    assert obs["observation"][0] - start > 0.5


def test_reset_distribution_and_goals() -> None:
    env = UR5ReacherEnv()
    goals = []
    for seed in range(200):
        obs, _ = env.reset(seed=seed)
        pan, lift, elbow = env.data.qpos
        assert abs(pan) <= np.pi / 8 and lift == pytest.approx(0.0032) and elbow == pytest.approx(-0.128)
        np.testing.assert_array_equal(env.data.qvel, np.zeros(3))
        goals.append(obs["desired_goal"])
    goals = np.array(goals)
    low, high = [-np.pi, -np.pi / 4, -np.pi / 4], [np.pi, 0.0, np.pi / 4]
    assert np.all(goals >= np.array(low, dtype=np.float32)) and np.all(goals <= np.array(high, dtype=np.float32))
    assert ur5_goal_is_feasible(goals).all()
    # Spread over the box, less what the screen removes: the wrist above 0.15 m needs a raised forearm
    # (elbow below -0.156 at lift 0), and no pan within ±π/4.
    assert np.all(goals.min(axis=0) < np.array(low) + 0.1)
    assert goals[:, 0].max() > np.pi - 0.1 and goals[:, 1].max() > -0.1 and goals[:, 2].max() > np.pi / 4 - 0.1
    assert np.abs(goals[:, 0]).min() > np.pi / 4
    assert np.sum(goals[:, 0] > 0) > 60 and np.sum(goals[:, 0] < 0) > 60


def test_goal_screen_uses_the_model_heights() -> None:
    env = UR5ReacherEnv()
    wrist = mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_GEOM, "wrist")
    forearm = mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_BODY, "forearm_link")
    angles = np.random.default_rng(0).uniform([-np.pi, -np.pi, -np.pi], [np.pi, np.pi, np.pi], size=(20, 3))
    elbow_heights, wrist_heights = ur5_joint_heights(angles)
    for joint_angles, elbow_height, wrist_height in zip(angles, elbow_heights, wrist_heights):
        env._set_state(joint_angles, np.zeros(3))
        assert env.data.xpos[forearm][2] == pytest.approx(elbow_height, abs=1e-6)
        assert env.data.geom_xpos[wrist][2] == pytest.approx(wrist_height, abs=1e-6)
    # By hand: lift 0 keeps the elbow at the shoulder's 0.089159 m; elbow -π/6 raises the wrist by
    # 0.39225 · sin(π/6) = 0.196125 to 0.285284.
    np.testing.assert_allclose(ur5_joint_heights(np.array([1.0, 0.0, -np.pi / 6])), [0.089159, 0.285284], atol=1e-6)
    assert ur5_goal_is_feasible(np.array([1.0, 0.0, -np.pi / 6]))
    assert not ur5_goal_is_feasible(np.array([0.5, 0.0, -np.pi / 6]))  # pan within π/4
    assert not ur5_goal_is_feasible(np.array([1.0, 0.0, -0.1]))  # wrist at 0.128 m
    # Lift 0.2 (lowered, outside the goal box) puts the elbow at 0.089159 - 0.425 · sin 0.2 = 0.004724 m: too
    # low, although the raised forearm holds the wrist at 0.004724 + 0.39225 · sin 1.3 = 0.382680 m.
    np.testing.assert_allclose(ur5_joint_heights(np.array([1.0, 0.2, -1.5])), [0.004725, 0.382680], atol=1e-6)
    assert not ur5_goal_is_feasible(np.array([1.0, 0.2, -1.5]))
    np.testing.assert_array_equal(ur5_goal_is_feasible(np.array([[1.0, 0.0, -0.5], [-1.0, 0.0, 0.5]])), [True, False])


def test_compute_reward_batch() -> None:
    env = UR5ReacherEnv()
    desired = np.zeros((6, 3), dtype=np.float32)
    achieved = np.array(
        [
            [0.0, 0.0, 0.0],
            [0.17, -0.17, 0.17],  # all just inside 10° = 0.1745
            [0.18, 0.0, 0.0],  # pan just outside
            [0.0, 0.0, -0.18],  # elbow just outside
            [2 * np.pi - 0.1, 0.0, 0.0],  # inside once the difference is wrapped
            [1.0, -0.5, 0.5],
        ],
        dtype=np.float32,
    )
    np.testing.assert_array_equal(env.compute_reward(achieved, desired, None), [0, 0, -1, -1, 0, -1])
    desired[:, 0] = -np.pi + 0.05
    achieved[:, 0] = np.pi - 0.05
    np.testing.assert_array_equal(env.compute_reward(achieved[:2], desired[:2], None), [0, 0])
    assert env.compute_reward(np.array([0.1, 0.1, 0.1]), np.zeros(3), {}) == 0.0
    assert env.compute_reward(np.array([0.1, 0.1, 0.2]), np.zeros(3), {}) == -1.0


def test_seeding_gives_identical_trajectories() -> None:
    def rollout(seed: int) -> np.ndarray:
        env = gym.make("UR5Reacher-v1")
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(seed)
        trajectory = [np.concatenate([obs["observation"], obs["desired_goal"]])]
        for _ in range(30):
            obs, *_ = env.step(env.action_space.sample())
            trajectory.append(np.concatenate([obs["observation"], obs["desired_goal"]]))
        return np.array(trajectory)

    np.testing.assert_array_equal(rollout(5), rollout(5))
    assert not np.array_equal(rollout(5), rollout(6))


def test_subgoal_spec() -> None:
    env = UR5ReacherEnv()
    spec = env.subgoal_spec
    spec.check_observation_space(env.observation_space)
    np.testing.assert_allclose(spec.thresholds, [DEG10] * 3 + [2.0] * 3)
    assert spec.groups == [[0], [1], [2], [3], [4], [5]]
    np.testing.assert_allclose(spec.space.high, [np.pi] * 3 + [4.0] * 3, rtol=1e-6)
    np.testing.assert_allclose(spec.space.low, [-np.pi] * 3 + [-4.0] * 3, rtol=1e-6)
    obs, _ = env.reset(seed=1)
    for _ in range(10):
        obs, *_ = env.step(env.action_space.sample())
        achieved = spec.achieved_subgoal(obs["observation"])
        assert achieved.shape == (6,) and spec.space.contains(achieved)
        np.testing.assert_allclose(achieved[:3], obs["achieved_goal"], atol=1e-5)
    batch = np.array([[4.0, 0.0, -0.5, 5.0, -1.0, -9.0], [0.1, 0.2, 0.3, 0.0, 0.0, 0.0]])
    np.testing.assert_allclose(
        ur5_achieved_subgoal(batch),
        [[4.0 - 2 * np.pi, 0.0, -0.5, 4.0, -1.0, -4.0], [0.1, 0.2, 0.3, 0, 0, 0]],
        atol=1e-6,
    )
    assert spec.is_achieved(np.array([0.1, 0, 0, 1.9, 0, 0]), np.zeros(6))
    assert not spec.is_achieved(np.array([0.1, 0, 0, 2.1, 0, 0]), np.zeros(6))


def test_scripted_pd_controller_reaches_goals() -> None:
    """A joint PD controller with gravity compensation reaches random goals well within T = 600."""
    env = gym.make("UR5Reacher-v1")
    steps_needed = []
    for seed in range(10):
        obs, _ = env.reset(seed=seed)
        steps, terminated, truncated = 0, False, False
        while not (terminated or truncated):
            obs, reward, terminated, truncated, info = env.step(pd_controller(env.unwrapped, obs))
            steps += 1
        assert info["is_success"] and reward == 0.0, f"seed {seed}: goal not reached"
        steps_needed.append(steps)
    # Measured over 50 seeds: 50 / 50 within 8–65 steps (mean 33). With zero controls the arm only sags
    # (0 / 50 successes).
    assert max(steps_needed) < 200
    obs, _ = env.reset(seed=0)
    for _ in range(600):
        obs, reward, terminated, truncated, info = env.step(np.zeros(3, dtype=np.float32))
        if terminated or truncated:
            break
    assert truncated and not info["is_success"]


def test_rgb_array_frame_with_subgoal() -> None:
    env = UR5ReacherEnv(render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    try:
        plain = env.render()
    except RuntimeError as error:
        pytest.skip(f"no headless OpenGL backend for MuJoCo: {error}")
    assert plain.shape == (120, 160, 3) and plain.dtype == np.uint8
    env.show_subgoal(np.array([1.0, -0.5, 0.3, 1.0, 0.0, 0.0]), delta_t=8)
    with_subgoal = env.render()
    assert with_subgoal.shape == (120, 160, 3)
    assert np.abs(with_subgoal.astype(int) - plain.astype(int)).sum() > 0
    env.close()
