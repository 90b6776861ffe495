"""The lower level's view of the world: a timed-goal SMDP as a Gymnasium wrapper."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_hits.subgoals import SubgoalSpec, check_goal_observation_space
from sb3_hits.timed_goals import (
    segment_steps,
    time_left_of_feature,
    timed_goal_observation,
    timed_goal_observation_space,
    timed_goal_reward,
)
from sb3_hits_envs.hierarchy_wrappers import (
    HIERARCHY_TRUNCATED_KEY,
    INTERRUPT_SUBGOAL_KEY,
    EpisodeEndRule,
    HierarchyEpisodeEnd,
    InterruptSubgoal,
    env_goal_reached,
    subgoals_interrupted,
)

# (np_random) -> (subgoal, delta_t)
TimedSubgoalSampler = Callable[[np.random.Generator], tuple[np.ndarray, float]]


class TimedGoalWrapper(gym.Wrapper):
    """
    The lower level's timed-goal SMDP of a goal-based env.

    One episode of the wrapper is one timed subgoal ``(g, Δt)``: the agent observes the env state, the subgoal
    and the time left; the episode terminates when the time is up, with reward 1 if every group of the achieved
    subgoal is within its threshold of ``g`` at that step, else 0. No early stop when ``g`` is reached early.

    ``reset()`` draws a new timed subgoal (from ``options={"subgoal": g, "delta_t": dt}`` or the sampler) and
    continues from the env's current state; the underlying env is reset only when its own episode is over (or
    with ``options={"reset_env": True}``). The episode is truncated if the env's episode ends first.

    :param env: a goal-based env (Dict observation with ``observation``/``achieved_goal``/``desired_goal``)
    :param delta_t_max: Δt_max, the longest time a subgoal may take
    :param subgoal_spec: the subgoal spec (default: ``env.unwrapped.subgoal_spec``)
    :param subgoal_sampler: ``np_random -> (subgoal, delta_t)`` for subgoals not given in ``reset``
        (default: uniform over the subgoal space × (0, Δt_max))
    """

    def __init__(
        self,
        env: gym.Env,
        delta_t_max: float,
        subgoal_spec: SubgoalSpec | None = None,
        subgoal_sampler: TimedSubgoalSampler | None = None,
    ) -> None:
        super().__init__(env)
        check_goal_observation_space(env.observation_space)
        if delta_t_max < 1:
            raise ValueError(f"delta_t_max must be at least 1 env step, got {delta_t_max}.")
        self.subgoal_spec = subgoal_spec if subgoal_spec is not None else SubgoalSpec.from_env(env)
        self.subgoal_spec.check_observation_space(env.observation_space)
        self.delta_t_max = float(delta_t_max)
        self.subgoal_sampler = subgoal_sampler
        assert isinstance(env.observation_space, spaces.Dict)
        self.observation_space = timed_goal_observation_space(self.subgoal_spec, env.observation_space, delta_t_max)
        self._env_observation: dict[str, np.ndarray] | None = None
        self._env_episode_over = True
        self.subgoal = np.zeros(self.subgoal_spec.subgoal_dim, dtype=np.float32)
        self.time_left = 0.0

    def _sample_timed_subgoal(self) -> tuple[np.ndarray, float]:
        if self.subgoal_sampler is not None:
            return self.subgoal_sampler(self.np_random)
        space = self.subgoal_spec.space
        subgoal = self.np_random.uniform(space.low, space.high).astype(np.float32)
        return subgoal, float(self.np_random.uniform(0.0, self.delta_t_max))

    def _observation(self) -> dict[str, np.ndarray]:
        assert self._env_observation is not None
        return timed_goal_observation(
            self.subgoal_spec, self._env_observation["observation"], self.subgoal, self.time_left, self.delta_t_max
        )

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        options = dict(options or {})
        info: dict[str, Any] = {}
        if seed is not None or options.pop("reset_env", False) or self._env_episode_over:
            self._env_observation, info = self.env.reset(seed=seed, options=options.pop("env_options", None))
            self._env_episode_over = False
        if "subgoal" in options:
            subgoal = np.asarray(options["subgoal"], dtype=np.float32)
            delta_t = float(options.get("delta_t", self.delta_t_max))
        else:
            subgoal, delta_t = self._sample_timed_subgoal()
        if subgoal.shape != (self.subgoal_spec.subgoal_dim,):
            raise ValueError(f"A subgoal of shape {subgoal.shape} does not fit the subgoal space {self.subgoal_spec}.")
        if not 0.0 <= delta_t <= self.delta_t_max:
            raise ValueError(f"delta_t must lie in [0, delta_t_max={self.delta_t_max}], got {delta_t}.")
        self.subgoal, self.time_left = subgoal, delta_t
        show_subgoal = getattr(self.env.unwrapped, "show_subgoal", None)
        if show_subgoal is not None:
            show_subgoal(subgoal, delta_t)
        return self._observation(), info

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], SupportsFloat, bool, bool, dict[str, Any]]:
        self._env_observation, env_reward, env_terminated, env_truncated, info = self.env.step(action)
        self.time_left -= 1.0
        self._env_episode_over = bool(env_terminated or env_truncated)
        observation = self._observation()
        rewards, time_up_flags = timed_goal_reward(
            self.subgoal_spec.is_achieved, observation["achieved_goal"], self.subgoal, self.time_left
        )
        reward, time_up = float(rewards), bool(time_up_flags)
        info = {**info, "env_reward": env_reward, "is_success": bool(reward > 0)}
        return observation, reward, time_up, bool(self._env_episode_over and not time_up), info

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None, time_left: Any = None
    ) -> np.ndarray:
        """
        Vectorised lower-level reward: 1 where the time is up and the subgoal achieved, else 0.

        :param achieved_goal: achieved subgoals, shape ``(..., subgoal_dim)``
        :param desired_goal: subgoals, shape ``(..., subgoal_dim)``
        :param info: unused (Gymnasium's goal-env signature)
        :param time_left: normalized ``time_left`` after the step, shape ``(...)`` or ``(..., 1)``; default: due now
        :return: rewards in {0, 1}
        """
        if time_left is None:
            return self.subgoal_spec.is_achieved(achieved_goal, desired_goal).astype(np.float32)
        steps_left = time_left_of_feature(time_left, self.delta_t_max).reshape(np.shape(desired_goal)[:-1])
        rewards, _ = timed_goal_reward(self.subgoal_spec.is_achieved, achieved_goal, desired_goal, steps_left)
        return rewards


__all__ = [
    "HIERARCHY_TRUNCATED_KEY",
    "INTERRUPT_SUBGOAL_KEY",
    "EpisodeEndRule",
    "HierarchyEpisodeEnd",
    "InterruptSubgoal",
    "TimedGoalWrapper",
    "env_goal_reached",
    "segment_steps",
    "subgoals_interrupted",
    "timed_goal_observation",
    "timed_goal_observation_space",
]
