"""Evaluation of a hierarchy as in training: episodes end when the subgoal budget is used up."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from sb3_hits.checks import check_single_env
from sb3_hits.common import HierarchicalAlgorithm


def beyond_budget(model: HierarchicalAlgorithm, state: tuple[np.ndarray, ...]) -> bool:
    """
    Whether ``predict`` (of one env) has just gone past the subgoal budget, so that training would have ended the
    episode before this step (:meth:`~sb3_hits.common.HierarchicalAlgorithm.budget_exhausted`).
    """
    return bool(model.budget_exhausted(state)[0])


def evaluate_hierarchy(
    model: HierarchicalAlgorithm,
    env: gym.Env,
    n_eval_episodes: int = 10,
    deterministic: bool = True,
    seed: int | None = None,
    failure_return: float | None = None,
) -> dict[str, Any]:
    """
    Run episodes with ``model.predict`` and end each one when the env ends it or the subgoal budget is used up.

    :param model: a trained HiTS or HAC model
    :param env: a single (not vectorized) goal-based env
    :param n_eval_episodes: number of episodes
    :param deterministic: mean actions at every level (the paper's evaluation)
    :param seed: seed of the first episode's reset (then ``seed + i``)
    :param failure_return: return counted for an episode without success (e.g. ``-T`` for envs that give −1 per
        step, where an episode cut short by the budget would otherwise look better than one that ran to T)
    :return: ``{"success_rate", "mean_return", "returns", "lengths", "successes"}``
    """
    check_single_env(env, "evaluate_hierarchy")
    returns, lengths, successes = [], [], []
    for episode in range(n_eval_episodes):
        observation, _ = env.reset(seed=None if seed is None else seed + episode)
        state: tuple[np.ndarray, ...] | None = None
        episode_return, length, success = 0.0, 0, False
        while True:
            action, state = model.predict(observation, state=state, deterministic=deterministic)
            assert state is not None
            if beyond_budget(model, state):
                break
            observation, reward, terminated, truncated, info = env.step(action)
            episode_return += float(reward)
            length += 1
            success |= bool(info.get("is_success", reward == 0))
            if terminated or truncated:
                break
        if failure_return is not None and not success:
            episode_return = failure_return
        returns.append(episode_return)
        lengths.append(length)
        successes.append(success)
    return {
        "success_rate": float(np.mean(successes)),
        "mean_return": float(np.mean(returns)),
        "returns": returns,
        "lengths": lengths,
        "successes": successes,
    }
