"""The lower level's view of the world: a timed-goal SMDP as a Gymnasium wrapper."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_hits.buffers import TIME_LEFT_KEY, normalized_time_left
from sb3_hits.subgoals import SubgoalSpec, check_goal_observation_space

# (np_random) -> (subgoal, delta_t)
TimedSubgoalSampler = Callable[[np.random.Generator], tuple[np.ndarray, float]]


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


# Info key of a step whose truncation a hierarchy asked for (the subgoal budget ended the episode).
HIERARCHY_TRUNCATED_KEY = "hierarchy_truncated"
# Info key with which an env (or :class:`InterruptSubgoal`) ends the higher level's current subgoal at a step, e.g.
# Tennis2D at the ball's second bounce, so that a higher-level transition ends exactly at that event.
INTERRUPT_SUBGOAL_KEY = "interrupt_subgoal"


def subgoals_interrupted(infos: list[dict[str, Any]] | tuple[dict[str, Any], ...]) -> np.ndarray:
    """
    Per env of a VecEnv step, whether its env ended the current subgoal (``info["interrupt_subgoal"]``).

    :param infos: the step's infos
    :return: boolean mask
    """
    return np.array([bool(info.get(INTERRUPT_SUBGOAL_KEY, False)) for info in infos], dtype=bool)


def env_goal_reached(observation: dict[str, np.ndarray], compute_reward: Callable[..., Any]) -> bool:
    """Whether a goal env's observation reaches its goal: ``compute_reward`` gives 0 (HAC's test of the top goal)."""
    reward = compute_reward(observation["achieved_goal"], observation["desired_goal"], None)
    return bool(np.isclose(np.asarray(reward).reshape(-1)[0], 0.0))


@dataclass
class EpisodeEndRule:
    """
    When a hierarchy's next env step ends its episode, as a condition on that step's observation.

    Without ``goals`` the step ends it unconditionally (HiTS: the last subgoal's time is up). HAC ends the episode
    when its top level's action completes and it has no attempts left, or when the env goal is reached. Level ``l``
    completes its action if it has used its attempts under its goal (``exhausted[l]``) or the goal of a level
    ``k >= l`` holds (``goals[k]`` below the top; the env goal at the top, if ``env_goal``).

    :param spec: the subgoal spec that says whether a goal holds
    :param goals: the current goals of the levels below the top, lowest first, shape ``(levels - 1, subgoal_dim)``
    :param exhausted: per level, the top included, whether this step uses its last attempt
    :param env_goal: the env goal (``compute_reward`` 0) counts as the top level's goal
    """

    spec: SubgoalSpec | None = None
    goals: np.ndarray | None = None
    exhausted: tuple[bool, ...] = ()
    env_goal: bool = False

    def holds(self, observation: dict[str, np.ndarray], compute_reward: Callable[..., Any] | None = None) -> bool:
        """
        Whether the episode ends after a step that led to ``observation``.

        :param observation: the step's observation
        :param compute_reward: the env's ``compute_reward`` (for ``env_goal``)
        """
        if self.goals is None or self.spec is None:
            return True
        achieved_subgoal = self.spec.achieved_subgoal(np.asarray(observation["observation"]))
        achieved = [bool(flag) for flag in self.spec.is_achieved(achieved_subgoal, self.goals)]
        achieved.append(self.env_goal and compute_reward is not None and env_goal_reached(observation, compute_reward))
        return all(used or any(achieved[level:]) for level, used in enumerate(self.exhausted))


class HierarchyEpisodeEnd(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """
    Lets a hierarchy end an episode (its subgoal budget is used up; for HAC also the env goal reached in an env
    that does not terminate on it) as a truncation of the env's own step.

    Without it, HiTS and HAC reset the env themselves, which the wrappers around it do not see: a ``Monitor``
    writes no row for that episode and a ``VecNormalize`` hands over the reset observation unnormalised. Put it
    inside ``Monitor``; the envs of ``sb3_hits_envs`` and single envs (or ids) given to the algorithms have it.
    HAC's rule checks goals on the env's own observation: with observation normalisation (``VecNormalize``) it can
    disagree with the hierarchy, which then resets the env itself (with a warning).
    Before a step that may end the episode the hierarchy calls :meth:`request_episode_end` (through the VecEnv's
    ``env_method``); if the rule holds, the step returns ``truncated=True`` with ``info["hierarchy_truncated"]``.

    :param env: the env
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)
        self._rule: EpisodeEndRule | None = None
        self._end_at_env_goal = False
        self._end_at_interrupt = False

    def end_episodes_at_env_goal(self, enabled: bool) -> None:
        """
        Whether every step that reaches the env goal (``compute_reward`` 0) without terminating ends the episode,
        as HAC's episodes do; set once per ``learn`` by the hierarchy, so no request is needed at each step.

        :param enabled: end them or not
        """
        self._end_at_env_goal = enabled

    def end_episode_at_interrupt(self) -> None:
        """
        End the episode at the next step whose info interrupts the current subgoal (``info["interrupt_subgoal"]``):
        the hierarchy asks for it when its last budgeted subgoal starts; a reset clears it.
        """
        self._end_at_interrupt = True

    def request_episode_end(self, rule: EpisodeEndRule | None = None) -> None:
        """
        End the episode at the next step (if ``rule`` holds for its observation; always without a rule).

        :param rule: the condition, e.g. HAC's
        """
        self._rule = rule if rule is not None else EpisodeEndRule()

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        rule, self._rule = self._rule, None
        interrupted = self._end_at_interrupt and bool(info.get(INTERRUPT_SUBGOAL_KEY, False))
        if not (terminated or truncated) and (rule is not None or self._end_at_env_goal or interrupted):
            compute_reward = getattr(self.env.unwrapped, "compute_reward", None)
            ends = interrupted or (rule is not None and rule.holds(observation, compute_reward))
            if not ends and self._end_at_env_goal and compute_reward is not None:
                ends = env_goal_reached(observation, compute_reward)
            if ends:
                truncated = True
                info = {**info, HIERARCHY_TRUNCATED_KEY: True}
        return observation, reward, terminated, truncated, info

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        self._rule = None
        self._end_at_interrupt = False
        return self.env.reset(**kwargs)


class InterruptSubgoal(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """
    Ends the higher level's current subgoal at the steps where ``condition(observation, info)`` holds, by setting
    ``info["interrupt_subgoal"]``: HiTS and HAC then close the current higher-level transition at that step
    (the lower level's segment is cut and bootstrapped) and emit a new subgoal. Envs can also set the key
    themselves, as Tennis2D does at the ball's second bounce.

    :param env: the env
    :param condition: ``(observation, info) -> bool``
    """

    interrupts_subgoals = True

    def __init__(self, env: gym.Env, condition: Callable[[Any, dict[str, Any]], bool]) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, condition=condition)
        gym.Wrapper.__init__(self, env)
        self.condition = condition

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        if self.condition(observation, info):
            info = {**info, INTERRUPT_SUBGOAL_KEY: True}
        return observation, reward, terminated, truncated, info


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
        time_up = self.time_left <= 0.0
        reward = float(time_up and self.subgoal_spec.is_achieved(observation["achieved_goal"], self.subgoal))
        info = {**info, "env_reward": env_reward, "is_success": bool(reward > 0)}
        return observation, reward, bool(time_up), bool(self._env_episode_over and not time_up), info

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
        achieved = self.subgoal_spec.is_achieved(achieved_goal, desired_goal)
        if time_left is None:
            return achieved.astype(np.float32)
        steps_left = (np.asarray(time_left, dtype=np.float64).reshape(achieved.shape) + 1.0) * self.delta_t_max / 2.0
        return (achieved & (steps_left <= 1e-6)).astype(np.float32)
