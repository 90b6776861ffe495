"""
The wrappers through which hierarchies and envs agree on episode and subgoal ends, on NumPy and Gymnasium alone:
registered envs carry :class:`HierarchyEpisodeEnd` (so ``gym.make`` imports no torch), and envs or
:class:`InterruptSubgoal` end a hierarchy's current subgoal at events. ``sb3_hits.wrappers`` re-exports them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from sb3_hits_envs.core import SubgoalSpec

__all__ = [
    "HIERARCHY_TRUNCATED_KEY",
    "INTERRUPT_SUBGOAL_KEY",
    "EpisodeEndRule",
    "HierarchyEpisodeEnd",
    "InterruptSubgoal",
    "env_goal_reached",
    "subgoals_interrupted",
]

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
