"""
The timed goals of HiTS's lower level, in one place: its observation (the subgoal and the time left), its reward
(1 when the time is up and the subgoal achieved) and the length of its segments. The hierarchy's rollout, its
replay buffer's relabeling and :class:`~sb3_hits.wrappers.TimedGoalWrapper` all use these.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from gymnasium import spaces

from sb3_hits.subgoals import SubgoalSpec

TIME_LEFT_KEY = "time_left"


def normalized_time_left(time_left: np.ndarray | float, delta_t_max: float) -> np.ndarray:
    """The lower level's time feature: ``2 · time_left / Δt_max − 1``."""
    return np.asarray(2.0 * np.asarray(time_left, dtype=np.float64) / delta_t_max - 1.0, dtype=np.float32)


def time_left_of_feature(time_feature: np.ndarray, delta_t_max: float) -> np.ndarray:
    """
    The env steps left that a time feature encodes (inverse of :func:`normalized_time_left`), with the float32
    feature's round-off around 0 removed.

    :param time_feature: normalized times left
    :param delta_t_max: Δt_max
    """
    steps_left = (np.asarray(time_feature, dtype=np.float64) + 1.0) * delta_t_max / 2.0
    return np.where(np.abs(steps_left) <= 1e-6, 0.0, steps_left)


def timed_goal_reward(
    is_achieved: Callable[[np.ndarray, np.ndarray], np.ndarray],
    achieved_subgoal: np.ndarray,
    subgoal: np.ndarray,
    time_left: np.ndarray | float,
) -> tuple[np.ndarray, np.ndarray]:
    """
    The lower level's reward after a step: 1 where the subgoal's time is up and the subgoal achieved, else 0.

    :param is_achieved: ``(achieved_subgoal, subgoal) -> bool`` (the spec's ``is_achieved``)
    :param achieved_subgoal: the achieved subgoals after the step, shape ``(..., subgoal_dim)``
    :param subgoal: the subgoals, shape ``(..., subgoal_dim)``
    :param time_left: env steps left after the step, shape ``(...)``; the time is up at 0 or less
    :return: rewards (float32) and whether the time is up (the segment's end: terminal)
    """
    time_up = np.asarray(time_left) <= 0.0
    achieved = time_up & np.asarray(is_achieved(achieved_subgoal, subgoal), dtype=bool)
    return achieved.astype(np.float32), time_up


def timed_goal_observation_space(spec: SubgoalSpec, observation_space: spaces.Dict, delta_t_max: float) -> spaces.Dict:
    """
    The lower level's observation space: ``observation`` (the part the lower level sees), ``desired_goal`` (the
    subgoal), ``achieved_goal`` (f_G of the state) and ``time_left`` (``2 · Δt_remaining / Δt_max − 1``).

    :param spec: the subgoal spec
    :param observation_space: the env's goal-based observation space
    :param delta_t_max: Δt_max
    :return: the Dict space
    """
    flat_space = observation_space["observation"]
    assert isinstance(flat_space, spaces.Box)
    sample = spec.low_observation(np.zeros(flat_space.shape, dtype=np.float32))
    low_bounds = spec.low_observation(flat_space.low.astype(np.float32))
    high_bounds = spec.low_observation(flat_space.high.astype(np.float32))
    # f_G may leave the Box bounds (e.g. a ball outside the subgoal area): keep the goal keys unbounded.
    goal_space = spaces.Box(-np.inf, np.inf, shape=(spec.subgoal_dim,), dtype=np.float32)
    return spaces.Dict(
        {
            "observation": spaces.Box(low_bounds, high_bounds, shape=sample.shape, dtype=np.float32),
            "achieved_goal": goal_space,
            "desired_goal": goal_space,
            TIME_LEFT_KEY: spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float32),
        }
    )


def timed_goal_observation(
    spec: SubgoalSpec,
    observation: np.ndarray,
    subgoal: np.ndarray,
    time_left: np.ndarray | float,
    delta_t_max: float,
) -> dict[str, np.ndarray]:
    """
    Build (a batch of) lower-level observations.

    :param spec: the subgoal spec
    :param observation: ``observation["observation"]`` of the env, shape ``(..., obs_dim)``
    :param subgoal: shape ``(..., subgoal_dim)``
    :param time_left: env steps until the subgoal is due, shape ``(...)``
    :param delta_t_max: Δt_max
    :return: the lower level's Dict observation
    """
    time_feature = normalized_time_left(time_left, delta_t_max)
    return {
        "observation": spec.low_observation(observation),
        "achieved_goal": spec.achieved_subgoal(observation),
        "desired_goal": np.array(subgoal, dtype=np.float32),
        TIME_LEFT_KEY: time_feature[..., None],
    }


def segment_steps(delta_t: float) -> int:
    """Env steps the lower level stays in control for a timed subgoal: ``max(1, ⌈Δt⌉)``."""
    return max(1, math.ceil(delta_t))


__all__ = [
    "TIME_LEFT_KEY",
    "normalized_time_left",
    "segment_steps",
    "time_left_of_feature",
    "timed_goal_observation",
    "timed_goal_observation_space",
    "timed_goal_reward",
]
