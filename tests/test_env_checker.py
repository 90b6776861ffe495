"""sb3_hits.check_env: what it accepts, and the message of every problem it finds."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from sb3_hits import SubgoalSpec
from sb3_hits.env_checker import EnvCheckError, check_env
from sb3_hits_envs.momentum_gate import MomentumGateEnv

QUICK = dict(n_steps=400, warn=False)


def gate(max_steps: int = 100) -> gym.Env:
    return gym.wrappers.TimeLimit(MomentumGateEnv(), max_steps)


def test_a_sound_env_passes_with_its_figures() -> None:
    report = check_env("MomentumGate-v1", **QUICK)
    assert report.ok and report.errors == [] and report.warnings == []
    assert report.measured["T (max_episode_steps)"] == 100
    assert report.measured["delta_t_max"] == 10.0  # T / 10 without a budget
    assert "nothing to fix" in str(report)


def test_a_budget_that_cannot_cover_the_episode_is_a_warning() -> None:
    report = check_env(gate(), subgoal_budget=2, delta_t_max=10, **QUICK)
    assert report.warnings == [
        "subgoal_budget × Δt_max = 2 × 10 = 20 env steps is less than T = 100: every episode ends before the time "
        "limit, even with the longest subgoals. Raise delta_t_max or subgoal_budget, or pass subgoal_budget=None."
    ]
    with pytest.warns(UserWarning, match="is less than T = 100"):
        check_env(gate(), subgoal_budget=2, delta_t_max=10, n_steps=400)


def test_a_budget_notes_how_long_an_exploring_episode_lasts() -> None:
    report = check_env(gate(), subgoal_budget=10, **QUICK)
    assert report.warnings == []
    assert report.notes[0].startswith("With subgoal_budget=10, an episode ends after 10 subgoals, 10 × 5 ≈ 50 steps")


def test_a_subgoal_space_narrower_than_the_visited_states() -> None:
    # MomentumGate's cart starts at x = -0.5: a space of x in [-0.1, 0.1] holds none of the states visited first.
    narrow = SubgoalSpec(
        spaces.Box(np.array([-0.1, 0.0], dtype=np.float32), np.array([0.1, 1.0], dtype=np.float32)),
        [0.05, 0.2],
        indices=[0, 1],
    )
    report = check_env(gate(), subgoal_spec=narrow, **QUICK)
    assert len(report.warnings) == 1 and report.warnings[0].startswith("Subgoal dimension 0: ")
    assert "lie outside the subgoal space [-0.1, 0.1]" in report.warnings[0]


def test_thresholds_on_the_wrong_scale() -> None:
    loose = SubgoalSpec(
        spaces.Box(np.array([-1.0, 0.0], dtype=np.float32), np.array([1.0, 1.0], dtype=np.float32)),
        [1.5, 0.2],
        indices=[0, 1],
    )
    report = check_env(gate(), subgoal_spec=loose, **QUICK)
    assert report.warnings == [
        "Subgoal group [0]: its threshold 1.5 is 75% of the group's extent in the subgoal space (2): nearly every "
        "subgoal counts as achieved. Lower it."
    ]
    tight = SubgoalSpec(
        spaces.Box(np.array([-1.0, 0.0], dtype=np.float32), np.array([1.0, 1.0], dtype=np.float32)),
        [0.001, 0.2],
        indices=[0, 1],
    )
    (warning,) = check_env(gate(), subgoal_spec=tight, **QUICK).warnings
    assert warning.startswith("Subgoal group [0]: the state moves") and "its threshold 0.001" in warning


class NotVectorised(MomentumGateEnv):
    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return np.float32(-float(abs(achieved_goal.flat[0] - desired_goal.flat[0]) >= 0.05))  # type: ignore[return-value]


def test_errors_name_the_problem_and_the_fix() -> None:
    with pytest.raises(EnvCheckError, match=r"compute_reward returned shape \(\) for a batch of 400 goals"):
        check_env(gym.wrappers.TimeLimit(NotVectorised(), 100), **QUICK)
    no_spec = gate()
    no_spec.unwrapped.subgoal_spec = None  # type: ignore[attr-defined]
    with pytest.raises(EnvCheckError, match=r"No SubgoalSpec: set env\.unwrapped\.subgoal_spec"):
        check_env(no_spec, **QUICK)
    with pytest.raises(EnvCheckError, match=r"no time limit T .* Pass max_episode_steps= or delta_t_max="):
        check_env(MomentumGateEnv(), gymnasium_checks=False, **QUICK)
    with pytest.raises(EnvCheckError, match=r"Δt_max = 0\.5 env steps is below 1"):
        check_env(gate(), delta_t_max=0.5, **QUICK)
    with pytest.raises(EnvCheckError, match=r"The observation space must be a gymnasium\.spaces\.Dict"):
        check_env("Pendulum-v1", **QUICK)
