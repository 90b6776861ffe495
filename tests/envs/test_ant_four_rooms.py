"""Tests of AntFourRooms-v1 (SPEC §3.4, "AntFourRooms")."""

from __future__ import annotations

import pytest

# The env modules choose MuJoCo's headless OpenGL backend, so import them before anything imports mujoco.
import sb3_hits_envs.mujoco.mujoco_env  # isort: skip

pytest.importorskip("gymnasium_robotics")

from sb3_hits_envs.mujoco.ant_four_rooms import (  # isort: skip
    FOUR_ROOMS_MAP,
    AntFourRoomsEnv,
    ant_achieved_subgoal,
)

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_hits_envs  # noqa: F401  (registers the env ids)


@pytest.fixture(scope="module")
def env() -> AntFourRoomsEnv:
    return AntFourRoomsEnv()


def _ray_distance(env: AntFourRoomsEnv, start: list[float], direction: list[float]) -> tuple[float, str]:
    """Distance from ``start`` to the first static geom along ``direction``, and that geom's name."""
    geom_id = np.zeros(1, dtype=np.int32)
    distance = mujoco.mj_ray(
        env.model,
        env.data,
        np.array(start, dtype=np.float64),
        np.array(direction, dtype=np.float64),
        None,
        1,
        -1,
        geom_id,
    )
    return distance, env.model.geom(int(geom_id[0])).name if geom_id[0] >= 0 else ""


def test_check_env() -> None:
    made = gym.make("AntFourRooms-v1")
    gym_check_env(made.unwrapped)
    # SB3's checker calls env.compute_reward directly, which Gymnasium 1.x wrappers no longer forward.
    sb3_check_env(made.unwrapped)
    assert made.spec is not None and made.spec.max_episode_steps == 700


def test_model_matches_spec(env: AntFourRoomsEnv) -> None:
    model = env.model
    assert model.opt.timestep == pytest.approx(0.02)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert env.frame_skip == 15 and env.dt == pytest.approx(0.3)
    assert model.nu == 8
    np.testing.assert_allclose(model.actuator_gear[:, 0], 15.0)
    np.testing.assert_allclose(model.actuator_ctrlrange, [[-1.0, 1.0]] * 8)
    assert (model.nq, model.nv) == (15, 14)
    assert len(FOUR_ROOMS_MAP) == 34 and all(len(row) == 34 for row in FOUR_ROOMS_MAP)


def test_wall_geometry(env: AntFourRoomsEnv) -> None:
    """Rays at wall height: the cross spans 3.5 from the centre, doorways 3.5–6.5, stubs 6.5–8, arena ±8."""
    env.reset(seed=0)
    for sign in (1.0, -1.0):
        # Towards the vertical cross wall (thickness 1: its face at |x| = 0.5) beside the centre ...
        distance, _ = _ray_distance(env, [4.0 * sign, 2.0, 0.5], [-sign, 0.0, 0.0])
        assert distance == pytest.approx(3.5)
        # ... through the doorway up to the far outer wall ...
        distance, _ = _ray_distance(env, [4.0 * sign, 5.0 * sign, 0.5], [-sign, 0.0, 0.0])
        assert distance == pytest.approx(12.0)
        # ... and against a stub coming from the outer wall.
        distance, _ = _ray_distance(env, [4.0 * sign, 7.0 * sign, 0.5], [-sign, 0.0, 0.0])
        assert distance == pytest.approx(3.5)
        # The same along y.
        distance, _ = _ray_distance(env, [2.0, 4.0 * sign, 0.5], [0.0, -sign, 0.0])
        assert distance == pytest.approx(3.5)
        distance, _ = _ray_distance(env, [-5.0, 4.0 * sign, 0.5], [0.0, -sign, 0.0])
        assert distance == pytest.approx(12.0)
        distance, _ = _ray_distance(env, [0.0, 4.0 * sign, 0.5], [sign * 1.0, 0.0, 0.0])
        assert distance == pytest.approx(8.0 - 0.0)  # along a doorway line to the outer wall
    # Walls are 1 m high: a ray above them passes.
    distance, name = _ray_distance(env, [4.0, 2.0, 1.1], [-1.0, 0.0, 0.0])
    assert distance == -1 and name == ""


def test_reset_goal_and_start_rooms(env: AntFourRoomsEnv) -> None:
    for seed in range(100):
        obs, info = env.reset(seed=seed)
        goal, start = obs["desired_goal"], obs["achieved_goal"]
        assert np.all(np.abs(goal[:2]) >= 1.0 - 1e-6) and np.all(np.abs(goal[:2]) <= 6.0 + 1e-6)
        assert 0.45 <= goal[2] <= 0.55
        assert env.room_of(goal) != env.room_of(start)
        assert np.all(np.abs(np.abs(start[:2]) - 4.0) <= 1.0 + 1e-6)
        np.testing.assert_array_equal(env.data.qvel, 0.0)
        assert not info["is_success"]
    obs, _ = env.reset(seed=0, options={"goal": [5.0, -5.0, 0.5], "start": [-4.0, 4.0]})
    np.testing.assert_allclose(obs["desired_goal"], [5.0, -5.0, 0.5])
    np.testing.assert_allclose(obs["achieved_goal"][:2], [-4.0, 4.0])


def test_compute_reward_batch(env: AntFourRoomsEnv) -> None:
    desired = np.tile(np.array([3.0, 3.0, 0.5], dtype=np.float32), (5, 1))
    achieved = np.array(
        [[3.0, 3.0, 0.5], [3.39, 2.61, 0.69], [3.41, 3.0, 0.5], [3.0, 3.0, 0.71], [-3.0, 3.0, 0.5]],
        dtype=np.float32,
    )
    np.testing.assert_array_equal(env.compute_reward(achieved, desired, None), [0, 0, -1, -1, -1])
    assert env.compute_reward(achieved[1], desired[1], {}) == 0.0
    assert env.compute_reward(achieved[2], desired[2], {}) == -1.0


def test_success_terminates(env: AntFourRoomsEnv) -> None:
    env.reset(seed=0, options={"goal": [4.0, 4.0, 0.55], "start": [4.0, 4.0]})
    # The torso starts at z = 0.75 and settles onto its legs: success once it is below 0.75.
    for _ in range(10):
        obs, reward, terminated, truncated, info = env.step(np.zeros(8, dtype=np.float32))
        if terminated:
            break
    assert terminated and reward == 0.0 and info["is_success"] and not truncated
    assert reward == env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)


def test_seeding_gives_identical_trajectories() -> None:
    def rollout(seed: int) -> np.ndarray:
        made = gym.make("AntFourRooms-v1")
        obs, _ = made.reset(seed=seed)
        made.action_space.seed(seed)
        trajectory = [np.concatenate([obs["observation"], obs["desired_goal"]])]
        for _ in range(10):
            obs, *_ = made.step(made.action_space.sample())
            trajectory.append(np.concatenate([obs["observation"], obs["desired_goal"]]))
        return np.array(trajectory)

    np.testing.assert_array_equal(rollout(3), rollout(3))
    assert not np.array_equal(rollout(3), rollout(4))


def test_subgoal_spec(env: AntFourRoomsEnv) -> None:
    spec = env.subgoal_spec
    spec.check_observation_space(env.observation_space)
    np.testing.assert_allclose(spec.thresholds, [0.4, 0.4, 0.2, 0.8, 0.8])
    assert spec.groups == [[0], [1], [2], [3], [4]]
    np.testing.assert_allclose(spec.space.low, [-8, -8, 0, -3, -3])
    np.testing.assert_allclose(spec.space.high, [8, 8, 1, 3, 3])
    obs, _ = env.reset(seed=2)
    for _ in range(5):
        obs, *_ = env.step(env.action_space.sample())
        achieved = spec.achieved_subgoal(obs["observation"])
        assert achieved.shape == (5,) and spec.space.contains(achieved)
        np.testing.assert_allclose(achieved[:2], obs["achieved_goal"][:2])
        np.testing.assert_allclose(achieved[3:], np.clip(env.data.qvel[:2], -3, 3), rtol=1e-5, atol=1e-6)
    observation = np.zeros((2, 29), dtype=np.float32)
    observation[0, :3] = [1.0, -2.0, 1.4]
    observation[0, 15:17] = [5.0, -0.5]
    np.testing.assert_allclose(ant_achieved_subgoal(observation), [[1.0, -2.0, 1.0, 3.0, -0.5], [0, 0, 0, 0, 0]])


def test_random_ant_moves_but_stays_in_rooms(env: AntFourRoomsEnv) -> None:
    """Under random actions the ant moves, and its torso never enters a wall."""
    obs, _ = env.reset(seed=5)
    start = obs["achieved_goal"].copy()
    rng = np.random.default_rng(0)
    positions = []
    for _ in range(300):
        obs, *_ = env.step(rng.uniform(-1.0, 1.0, size=8).astype(np.float32))
        positions.append(obs["achieved_goal"])
    positions = np.array(positions)
    assert np.max(np.linalg.norm(positions[:, :2] - start[:2], axis=1)) > 0.3
    torso_radius = 0.25
    assert np.all(np.abs(positions[:, :2]) <= 8.0 - torso_radius + 0.05)
    in_cross = (np.abs(positions[:, 0]) < 0.5 + torso_radius - 0.05) & (np.abs(positions[:, 1]) < 3.5)
    assert not np.any(in_cross)


def test_rgb_array_frame_with_subgoal() -> None:
    render_env = AntFourRoomsEnv(render_mode="rgb_array", width=160, height=120)
    render_env.reset(seed=0)
    try:
        plain = render_env.render()
    except RuntimeError as error:
        pytest.skip(f"no headless OpenGL backend for MuJoCo: {error}")
    assert plain.shape == (120, 160, 3) and plain.dtype == np.uint8
    render_env.show_subgoal(np.array([-3.0, 4.0, 0.5, 2.0, -1.0]), delta_t=5)
    with_subgoal = render_env.render()
    assert with_subgoal.shape == (120, 160, 3)
    assert np.abs(with_subgoal.astype(int) - plain.astype(int)).sum() > 0
    render_env.close()
