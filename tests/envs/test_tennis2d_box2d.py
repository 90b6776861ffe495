"""Tests of Tennis2DBox2D-v1, Tennis2D on the original's Box2D physics."""

from __future__ import annotations

import math
import pathlib
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils import seeding
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_hits_envs  # noqa: F401  (registers the env ids)
from sb3_hits_envs.tennis2d import Tennis2DEnv

pytest.importorskip("Box2D")
from sb3_hits_envs.tennis2d.tennis2d_box2d import Tennis2DBox2DEnv

BALL_MASS = 0.01 * math.pi * 0.05**2


def _zero() -> np.ndarray:
    return np.zeros(3, dtype=np.float32)


def test_check_env_and_same_spaces_as_tennis2d() -> None:
    env = gym.make("Tennis2DBox2D-v1")
    gym_check_env(env.unwrapped)
    sb3_check_env(env.unwrapped)
    assert env.spec is not None and env.spec.max_episode_steps == 500
    reference = Tennis2DEnv()
    assert env.observation_space == reference.observation_space
    assert env.action_space == reference.action_space
    spec = env.unwrapped.subgoal_spec
    np.testing.assert_array_equal(spec.thresholds, reference.subgoal_spec.thresholds)
    assert env.unwrapped.hindsight_goal_filter is reference.hindsight_goal_filter


def test_first_observation_and_frame_match_the_pymunk_env() -> None:
    box2d, pymunk = Tennis2DBox2DEnv(render_mode="rgb_array", original_ball_spin=False), Tennis2DEnv("rgb_array")
    observation, _ = box2d.reset(seed=5)
    reference, _ = pymunk.reset(seed=5)
    # Joint angles 0.25π and -0.5π over 1.3 · 0.7π: 0.274725 and -0.549451.
    np.testing.assert_allclose(observation["observation"][:2], [0.274725, -0.549451], atol=1e-6)
    np.testing.assert_allclose(observation["observation"], reference["observation"], atol=1e-6)
    np.testing.assert_array_equal(box2d.render(), pymunk.render())


def test_free_flight_is_one_symplectic_euler_step_with_drag() -> None:
    env = Tennis2DBox2DEnv()
    env.reset(seed=0)
    env._ball.position, env._ball.linearVelocity = (6.0, 1.2), (-5.4, 0.0)
    env.step(_zero())
    # Drag 5e-7 · 5.4 · 5.4 N over the ball's mass 7.853982e-5 kg: +0.185638 m/s² on vx; gravity -8 on vy.
    # v' = (-5.4 + 0.01 · 0.185638, -0.08), x' = x + 0.01 · v'.
    x, y, vx, vy, spin = env._ball_state()
    drag_acceleration = 5e-7 * 5.4 * 5.4 / BALL_MASS
    assert drag_acceleration == pytest.approx(0.185638, abs=1e-6)
    np.testing.assert_allclose([vx, vy], [-5.398144, -0.08], atol=1e-5)
    np.testing.assert_allclose([x, y], [5.946019, 1.1992], atol=1e-5)
    assert spin == 0.0


def test_the_ball_keeps_the_previous_episodes_spin_as_in_the_original() -> None:
    env = Tennis2DBox2DEnv()
    observation, _ = env.reset(seed=1)
    assert observation["observation"][10] == 0.0  # a new env's ball has never turned
    for _ in range(300):
        env.step(_zero())
    last_spin = env._ball_state()[4]
    assert abs(last_spin) > 10.0  # rolling on the ground
    observation, _ = env.reset()  # as training resets: the world and the ball's spin carry over
    assert observation["observation"][10] == pytest.approx(last_spin / 5.0, rel=1e-6)
    for _ in range(300):
        env.step(_zero())
    observation, _ = env.reset(seed=2)  # a seed gives a new world: the ball has not turned
    assert observation["observation"][10] == 0.0


def test_without_the_quirk_the_gun_spin_is_drawn_from_the_same_stream() -> None:
    quirk, drawn = Tennis2DBox2DEnv(), Tennis2DBox2DEnv(original_ball_spin=False)
    with_quirk, _ = quirk.reset(seed=3)
    observation, _ = drawn.reset(seed=3)
    rng, _ = seeding.np_random(3)
    height, speed, angle, spin = rng.normal(1.2, 0.1), rng.normal(5.4, 0.2), rng.uniform(-0.1, 0.1), rng.normal(0, 5)
    angle *= math.pi
    expected = [6.0 / 6.0, height / 6.0, -speed * math.cos(angle) / 5.4, speed * math.sin(angle) / 5.4, spin / 5.0]
    np.testing.assert_allclose(observation["observation"][6:11], expected, atol=1e-6)
    np.testing.assert_array_equal(with_quirk["observation"][6:10], observation["observation"][6:10])


def test_bounces_counted_and_none_below_box2ds_restitution_threshold() -> None:
    env = Tennis2DBox2DEnv()
    # Dropped from 0.5 m (centre): bounces 1 and 2 counted one step at a time, flag 12 only at the second.
    env.reset(seed=0)
    env._ball.position, env._ball.linearVelocity = (4.0, 0.5), (0.0, 0.0)
    counts, flags = [], []
    for _ in range(150):
        observation, *_, info = env.step(_zero())
        counts.append(info["n_bounces"])
        flags.append(observation["observation"][12])
    assert counts[-1] == 2 and max(np.diff([0, *counts])) == 1
    assert [step for step, flag in enumerate(flags) if flag] == [counts.index(2)]
    # Dropped from 0.1 m, the ball meets the ground at sqrt(2 · 8 · 0.04) = 0.8 m/s, below Box2D's 1 m/s
    # restitution threshold: one contact, no rebound; it rests on the ground's 0.01 m skin (centre near 0.055 m).
    env.reset(seed=0)
    env._ball.position, env._ball.linearVelocity = (4.0, 0.1), (0.0, 0.0)
    for _ in range(100):
        *_, info = env.step(_zero())
    _, y, _, vy, _ = env._ball_state()
    assert info["n_bounces"] == 1
    assert 0.054 < y < 0.061 and abs(vy) < 1e-6


def test_a_ball_leaving_the_field_stays_in_the_simulation() -> None:
    env = Tennis2DBox2DEnv()
    env.reset(seed=1)
    for _ in range(500):
        observation, *_, info = env.step(_zero())
        if info["ball_out"]:
            break
    assert info["ball_out"] and observation["observation"][6] * 6.0 < -1.0
    after, *_ = env.step(_zero())
    assert after["observation"][6] < observation["observation"][6]  # still moving left, not frozen


def test_same_seed_same_episode() -> None:
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.0, 1.0, size=(200, 3)).astype(np.float32)
    runs = []
    for _ in range(2):
        env = Tennis2DBox2DEnv()
        env.reset(seed=7)
        runs.append(np.array([env.step(action)[0]["observation"] for action in actions]))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_missing_box2d_names_the_fix(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "Box2D", None)
    with pytest.raises(ImportError, match=r"Tennis2DBox2D-v1 needs the Box2D .*pip install box2d"):
        Tennis2DBox2DEnv()


def test_racket_hits_are_counted_and_are_not_bounces() -> None:
    env = Tennis2DBox2DEnv()
    env.reset(seed=0)
    # Straight down onto the racket, whose centre is at (1.010607, 0.717713) in the initial pose.
    env._ball.position, env._ball.linearVelocity = (1.0, 1.0), (0.0, -2.0)
    for _ in range(30):
        *_, info = env.step(_zero())
    assert info["racket_hits"] == 1 and info["n_bounces"] == 0


def test_steps_like_roboball2d_across_episodes() -> None:
    # The original's physics library, if installed (not a dependency): one world and one env through 3 episodes.
    pytest.importorskip("roboball2d")
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2] / "benchmarks"))
    import tennis_engines

    assert tennis_engines.roboball2d_difference(episodes=3, hold=10) == 0.0
