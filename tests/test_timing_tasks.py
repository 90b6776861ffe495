"""The untuned dynamic tasks of benchmarks/timing_tasks.py: their mechanics, worked out by hand."""

from __future__ import annotations

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import timing_tasks


def accelerate(env: gym.Env, steps: int) -> None:
    for _ in range(steps):
        env.step(np.array([1.0], dtype=np.float32))


def test_the_four_tasks_are_registered_with_their_time_limits() -> None:
    for env_id, (_, max_steps) in timing_tasks.TASKS.items():
        assert gym.spec(env_id).max_episode_steps == max_steps
    assert timing_tasks.TUNING_TASKS == ("DoorTiming-v0",)


def test_running_into_the_closed_door_wrecks_the_point_and_an_open_door_lets_it_through() -> None:
    env = gym.make("DoorTiming-v0").unwrapped
    env.reset(seed=0)
    env.opens_at = 100
    # Full throttle: v = 0.002·t up to 0.03 at t = 15 (x = -0.8 + 0.24 = -0.56), then 0.03 per step, so the
    # point would enter the door [0, 0.05) at step 34 (x = -0.56 + 19·0.03 = 0.01).
    accelerate(env, 33)
    assert env.x == pytest.approx(-0.02) and not env.wrecked
    accelerate(env, 1)
    assert env.wrecked and env.x == pytest.approx(-1e-3) and env.v == 0.0
    accelerate(env, 10)
    assert env.x == pytest.approx(-1e-3)
    env.reset(seed=0)
    env.opens_at = 30  # open at steps 30 to 39
    accelerate(env, 34)
    assert not env.wrecked and env.x == pytest.approx(0.01)
    observation = env._observation()["observation"]
    assert observation[2:] == pytest.approx([2 * 34 / 150 - 1, 2 * 30 / 150 - 1])


def test_the_periodic_gate_opens_ten_of_forty_steps_and_shows_its_phase() -> None:
    env = gym.make("PeriodicGate-v0").unwrapped
    env.reset(seed=0)
    env.offset = 0
    closed = []
    for step in range(80):
        env.step_count = step
        closed.append(env._blocked())
    assert closed == ([False] * 10 + [True] * 30) * 2
    env.step_count = 10
    assert env._extra_observation() == pytest.approx([1.0, 0.0], abs=1e-12)  # a quarter of the cycle


def test_brake_reach_needs_the_point_at_rest() -> None:
    env = gym.make("BrakeReach-v0").unwrapped
    achieved = np.array([[0.31, 0.1], [0.31, 0.3], [0.4, 0.0]], dtype=np.float32)
    desired = np.array([[0.3, 0.0]] * 3, dtype=np.float32)
    assert env.compute_reward(achieved, desired, {}).tolist() == [0.0, -1.0, -1.0]


def test_the_moving_window_blocks_outside_its_opening() -> None:
    env = gym.make("MovingWindow-v0").unwrapped
    env.reset(seed=0)
    env.phase = np.pi / 2  # centre 0.5·sin(2π·t/60 + π/2): 0.5 at t = 0, 0 at t = 15
    env.position, env.velocity = np.array([0.0, -0.01]), np.array([0.0, 0.03])
    env.step_count = 14
    env.step(np.zeros(2, dtype=np.float32))  # t = 15: the window is centred on x = 0
    assert env.position[1] == pytest.approx(0.02)
    env.position, env.velocity = np.array([0.5, -0.01]), np.array([0.0, 0.03])
    env.step_count = 14
    env.step(np.zeros(2, dtype=np.float32))  # x = 0.5 is 0.5 from the centre: the wall
    assert env.position[1] == pytest.approx(-1e-3) and env.velocity[1] == 0.0
