"""Evaluation for rl-zoo runs: hierarchies end episodes at their subgoal budget, as in training."""

from __future__ import annotations

import os
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import load_env_creator
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from sb3_hits.common import HierarchicalAlgorithm
from sb3_hits.evaluation import evaluate_hierarchy


def env_class(env_id: str) -> type | None:
    """The class a registered env id makes (its declarations are class attributes), ``None`` if it has none."""
    try:
        entry_point = gym.spec(env_id).entry_point
    except gym.error.Error:
        return None
    try:
        creator = load_env_creator(entry_point) if isinstance(entry_point, str) else entry_point
    except (ImportError, AttributeError):
        return None
    return creator if isinstance(creator, type) else None


def default_metric(env_id: str) -> str:
    """
    ``"return"`` for the envs whose class declares ``objective = "return"`` (Drawbridge, Ball in cup) or
    ``return_objective``, else ``"success"``.
    """
    declared = env_class(env_id)
    objective = getattr(declared, "objective", None) or (
        "return" if getattr(declared, "return_objective", False) else "success"
    )
    return str(objective)


def failure_return(env_id: str) -> float | None:
    """
    The return an unsuccessful evaluation episode counts: ``failure_return_per_step`` (the env class's
    declaration; Drawbridge: −1) times the time limit, ``None`` (its own return) for envs that declare none.
    """
    per_step = getattr(env_class(env_id), "failure_return_per_step", None)
    if per_step is None:
        return None
    max_steps = gym.spec(env_id).max_episode_steps
    return None if max_steps is None else float(per_step) * max_steps


def evaluate_model(
    model: BaseAlgorithm,
    env: VecEnv | gym.Env,
    n_eval_episodes: int,
    deterministic: bool = True,
    failure_return: float | None = None,
) -> dict[str, Any]:
    """
    Run evaluation episodes. Hierarchies use :func:`sb3_hits.evaluation.evaluate_hierarchy` on each env of a
    ``DummyVecEnv`` (episodes end at the subgoal budget); other models and VecEnvs use SB3's ``evaluate_policy``.

    :param model: the model
    :param env: a VecEnv or a single env
    :param n_eval_episodes: episodes in total
    :param deterministic: deterministic actions
    :param failure_return: return counted for an unsuccessful hierarchy episode (see :func:`failure_return`)
    :return: ``{"success_rate", "mean_return", "returns", "lengths", "successes"}``
    """
    if isinstance(model, HierarchicalAlgorithm):
        single_envs = env.envs if isinstance(env, DummyVecEnv) else None if isinstance(env, VecEnv) else [env]
        if single_envs is not None:
            returns: list[float] = []
            lengths: list[int] = []
            successes: list[bool] = []
            # Split the episodes over the envs, as evaluate_policy does.
            for index, single_env in enumerate(single_envs):
                n_episodes = (n_eval_episodes + len(single_envs) - 1 - index) // len(single_envs)
                if n_episodes == 0:
                    continue
                result = evaluate_hierarchy(
                    model, single_env, n_episodes, deterministic=deterministic, failure_return=failure_return
                )
                returns += result["returns"]
                lengths += result["lengths"]
                successes += result["successes"]
            return _summary(returns, lengths, successes)
        warnings.warn(
            f"{type(env).__name__} is evaluated with SB3's evaluate_policy: episodes do not end at the subgoal "
            "budget. Use a DummyVecEnv for evaluations as in training.",
            stacklevel=2,
        )
    success_flags: list[bool] = []

    def record_success(local_vars: dict[str, Any], _: dict[str, Any]) -> None:
        if local_vars["done"]:
            success_flags.append(bool(local_vars["info"].get("is_success", False)))

    returns, lengths = evaluate_policy(  # type: ignore[assignment]
        model,
        env,
        n_eval_episodes=n_eval_episodes,
        deterministic=deterministic,
        return_episode_rewards=True,
        callback=record_success,
    )
    return _summary(list(returns), list(lengths), success_flags)


def _summary(returns: list[float], lengths: list[int], successes: list[bool]) -> dict[str, Any]:
    return {
        "success_rate": float(np.mean(successes)) if successes else 0.0,
        "mean_return": float(np.mean(returns)),
        "returns": returns,
        "lengths": lengths,
        "successes": successes,
    }


class HierarchyEvalCallback(EvalCallback):
    """
    SB3's ``EvalCallback`` (same files, logs and best-model saving) evaluating with :func:`evaluate_model`, so
    that a hierarchy's evaluation episodes end at its subgoal budget, as its training episodes do.

    :param args: ``EvalCallback``'s arguments
    :param failure_return: return counted for an unsuccessful episode (see :func:`failure_return`)
    :param kwargs: ``EvalCallback``'s keyword arguments
    """

    def __init__(self, *args: Any, failure_return: float | None = None, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.failure_return = failure_return

    def _on_step(self) -> bool:
        if self.eval_freq <= 0 or self.n_calls % self.eval_freq != 0:
            return True
        result = evaluate_model(
            self.model, self.eval_env, self.n_eval_episodes, self.deterministic, failure_return=self.failure_return
        )
        self._is_success_buffer = list(result["successes"])
        return self._record(result["returns"], result["lengths"])

    def _record(self, episode_rewards: list[float], episode_lengths: list[int]) -> bool:
        """Store, print and log one evaluation and save a new best model, as ``EvalCallback`` does."""
        if self.log_path is not None:
            self.evaluations_timesteps.append(self.num_timesteps)
            self.evaluations_results.append(episode_rewards)
            self.evaluations_length.append(episode_lengths)
            self.evaluations_successes.append(self._is_success_buffer)
            np.savez(
                self.log_path,
                timesteps=self.evaluations_timesteps,
                results=self.evaluations_results,
                ep_lengths=self.evaluations_length,
                successes=self.evaluations_successes,
            )
        mean_reward, std_reward = float(np.mean(episode_rewards)), float(np.std(episode_rewards))
        mean_length = float(np.mean(episode_lengths))
        success_rate = float(np.mean(self._is_success_buffer))
        self.last_mean_reward = mean_reward
        if self.verbose >= 1:
            print(
                f"Eval num_timesteps={self.num_timesteps}, episode_reward={mean_reward:.2f} +/- {std_reward:.2f}, "
                f"episode length {mean_length:.1f}, success rate {100 * success_rate:.0f}%"
            )
        self.logger.record("eval/mean_reward", mean_reward)
        self.logger.record("eval/mean_ep_length", mean_length)
        self.logger.record("eval/success_rate", success_rate)
        self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        self.logger.dump(self.num_timesteps)
        continue_training = True
        if mean_reward > self.best_mean_reward:
            if self.verbose >= 1:
                print("New best mean reward!")
            if self.best_model_save_path is not None:
                self.model.save(os.path.join(self.best_model_save_path, "best_model"))
            self.best_mean_reward = mean_reward
            if self.callback_on_new_best is not None:
                continue_training = self.callback_on_new_best.on_step()
        if self.callback is not None:
            continue_training = continue_training and self._on_event()
        return continue_training
