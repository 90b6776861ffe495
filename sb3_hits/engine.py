"""
The episode engine that HiTS and HAC share: it steps the envs, hands each step to the algorithm, ends episodes (by
the env, the subgoal budget or the goal) through the envs' :class:`~sb3_hits.wrappers.HierarchyEpisodeEnd`, and
keeps the episodes' statistics and the logs.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_util import is_wrapped
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.type_aliases import GymEnv

from sb3_hits import checks
from sb3_hits.levels import Rollout, RolloutStats
from sb3_hits.wrappers import EpisodeEndRule, HierarchyEpisodeEnd, subgoals_interrupted


class EpisodeEngine(BaseAlgorithm):
    """
    Base of :class:`~sb3_hits.common.HierarchicalAlgorithm`: a rollout step of every env and the ends of episodes.

    An algorithm defines what its levels do at a step (:meth:`_act`), what a step completed at every level
    (:meth:`_record_step`) and its :class:`~sb3_hits.levels.Rollout` (:meth:`_new_rollout`); the engine steps the
    envs, counts the episodes' returns, lengths and successes, and ends the episodes that are over.
    """

    # Set by the hierarchy's constructor and at the start of ``learn``.
    _rollout: Any
    _step_locals: dict[str, Any]
    _episode_end_wrapped: np.ndarray
    _interrupting_envs: bool
    _warned_direct_reset: bool
    check_finite: bool

    def _env_actions(self, scaled_actions: np.ndarray) -> np.ndarray:
        """Map level 0's squashed actions onto the env's action space."""
        raise NotImplementedError

    def _setup_learn(self, *args: Any, **kwargs: Any) -> Any:
        result = super()._setup_learn(*args, **kwargs)
        assert self.env is not None
        # Which envs can be told to end episodes, and whether they interrupt subgoals at events.
        self._episode_end_wrapped = np.asarray(self.env.env_is_wrapped(HierarchyEpisodeEnd), dtype=bool)
        self._interrupting_envs = self._envs_interrupt_subgoals()
        self._check_episode_end_requests()
        return result

    def _step_env(self, actions: np.ndarray) -> tuple[Any, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """
        Step the VecEnv; refuse non-finite observations and rewards unless ``check_finite`` is off.

        :param actions: the env actions
        :return: the VecEnv's observations, rewards, dones and infos
        """
        assert self.env is not None
        new_obs, rewards, dones, infos = self.env.step(actions)
        if getattr(self, "check_finite", True):
            assert isinstance(new_obs, dict)
            checks.check_finite_step(type(self).__name__, self.num_timesteps + 1, new_obs, rewards, infos)
        return new_obs, rewards, dones, infos

    def _new_rollout(self) -> Rollout:
        raise NotImplementedError

    def _rollout_step(self) -> int:
        """
        Advance every env by one step: the levels act (:meth:`_act`), the env steps, the algorithm records what
        the step completed (:meth:`_record_step`), and the episodes that are over end (:meth:`_end_episode`).

        :return: the number of episodes that ended
        """
        observation = self._last_obs
        assert isinstance(observation, dict)
        low_observation, scaled_actions = self._act(observation)
        actions = self._env_actions(scaled_actions)
        self._request_budget_episode_ends()
        new_obs, rewards, dones, infos = self._step_env(actions)
        assert isinstance(new_obs, dict)
        step = EnvStep(
            low_observation, scaled_actions, self._terminal_observations(new_obs, dones, infos), rewards, dones, infos
        )
        successes, episode_over = self._record_step(step)
        for env_index, tally in enumerate(self._rollout.tallies):
            tally.add_step(float(rewards[env_index]), bool(successes[env_index]))
        for env_index in map(int, np.flatnonzero(episode_over)):
            self._end_episode(env_index, new_obs, env_done=bool(dones[env_index]))
        self._last_obs = new_obs
        # The step's variables under the names SB3's callbacks read from `self.locals` ("dones": episode ends).
        self._step_locals = {
            "new_obs": new_obs,
            "actions": actions,
            "rewards": rewards,
            "dones": episode_over,
            "infos": infos,
        }
        return int(episode_over.sum())

    def _act(self, observation: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """
        The levels act for one env step of every env: the higher ones emit the subgoals that are due.

        :param observation: the env's batched observation
        :return: level 0's observation and its scaled actions
        """
        raise NotImplementedError

    def _request_budget_episode_ends(self) -> None:
        """Before the env steps: ask the envs whose last budgeted subgoal this step may end to end the episode."""

    def _record_step(self, step: EnvStep) -> tuple[np.ndarray, np.ndarray]:
        """
        Record what the env step completed at every level: transitions, segments, the levels' episodes.

        :param step: the env step
        :return: per env, whether the step counts as a success and whether the episode is over (by the env, the
            subgoal budget or the goal)
        """
        raise NotImplementedError

    def _end_episode(self, env_index: int, new_obs: dict[str, np.ndarray], env_done: bool) -> None:
        """
        Env ``env_index``'s episode is over: reset the env if the hierarchy ended it, log the episode and start
        the next one.

        :param env_index: the env
        :param new_obs: the VecEnv's observations after the step (the reset observation is written in)
        :param env_done: the env ended the episode (the VecEnv reset it already)
        """
        if not env_done:
            # The subgoal budget (or HAC's goal) ended the episode: a truncation the higher levels bootstrap through.
            reset_obs = self._reset_env(env_index)
            for key in new_obs:
                new_obs[key][env_index] = reset_obs[key]
        tally = self._rollout.tallies[env_index]
        self._end_episode_stats(tally.episode_return, tally.episode_length, tally.episode_success)
        self._rollout.restart(env_index)

    def budget_used(self, subgoals: int | np.ndarray) -> np.ndarray:
        """
        Whether ``subgoals`` subgoals of the top level (per env) use up the subgoal budget (never without one).

        :param subgoals: the top level's subgoals (actions) so far
        """
        budget = getattr(self, "subgoal_budget", None)
        return np.asarray(subgoals) >= (np.inf if budget is None else budget)

    def budget_exhausted(self, state: tuple[np.ndarray, ...]) -> np.ndarray:
        """
        Per env of a state that :meth:`predict` returned, whether the subgoal budget was used up before the step
        about to be taken, so that training would have ended the episode (see
        :func:`sb3_hits.evaluation.evaluate_hierarchy`).

        :param state: the state :meth:`predict` returned
        """
        return self.budget_used(self._completed_subgoals(state))

    def _completed_subgoals(self, state: tuple[np.ndarray, ...]) -> np.ndarray:
        """Per env of :meth:`predict`'s state, the top level's subgoals completed before the step about to be taken."""
        raise NotImplementedError

    def started_subgoal(
        self, state: tuple[np.ndarray, ...], previous: tuple[np.ndarray, ...] | None
    ) -> tuple[np.ndarray, float | None] | None:
        """
        The subgoal of the lowest level and its Δt (``None`` without time) if the :meth:`predict` call that
        returned ``state`` (of one env) handed it a new one, else ``None``: for envs that draw subgoals.

        :param state: the state the call returned
        :param previous: the state the call was given (``None`` at an episode's start)
        """
        raise NotImplementedError

    def _record_hierarchy_stats(self) -> None:
        """Log the hierarchy's metrics (subgoal achievement rate, mean Δt, testing-penalty rate)."""
        stats = getattr(self._rollout, "stats", None)
        if isinstance(stats, RolloutStats):
            stats.record(self.logger)

    def _dump_logs(self) -> None:
        assert self.ep_info_buffer is not None and self.ep_success_buffer is not None
        elapsed = max((time.time_ns() - self.start_time) / 1e9, 1e-9)
        fps = int((self.num_timesteps - self._num_timesteps_at_start) / elapsed)
        self.logger.record("time/episodes", self._episode_num, exclude="tensorboard")
        if len(self.ep_info_buffer) > 0:
            self.logger.record("rollout/ep_rew_mean", float(np.mean([info["r"] for info in self.ep_info_buffer])))
            self.logger.record("rollout/ep_len_mean", float(np.mean([info["l"] for info in self.ep_info_buffer])))
        if len(self.ep_success_buffer) > 0:
            self.logger.record("rollout/success_rate", float(np.mean(self.ep_success_buffer)))
        self._record_hierarchy_stats()
        self.logger.record("time/fps", fps)
        self.logger.record("time/time_elapsed", int(elapsed), exclude="tensorboard")
        self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        self.logger.dump(step=self.num_timesteps)

    def _end_episode_stats(self, episode_return: float, episode_length: int, success: bool) -> None:
        assert self.ep_info_buffer is not None and self.ep_success_buffer is not None
        self.ep_info_buffer.append({"r": episode_return, "l": episode_length, "t": time.time() - self.start_time / 1e9})
        self.ep_success_buffer.append(float(success))
        self._episode_num += 1

    @staticmethod
    def _terminal_observations(
        new_obs: dict[str, np.ndarray], dones: np.ndarray, infos: list[dict[str, Any]]
    ) -> dict[str, np.ndarray]:
        """The true next observations: the VecEnv has already reset envs that are done."""
        next_obs = {key: value.copy() for key, value in new_obs.items()}
        for env_index in np.flatnonzero(dones):
            terminal = infos[env_index].get("terminal_observation")
            if terminal is not None:
                for key in next_obs:
                    next_obs[key][env_index] = terminal[key]
        return next_obs

    def _check_episode_end_requests(self) -> None:
        """
        Tell the wrapped envs whether reaching the env goal ends an episode (HAC's does, HiTS's does not), and
        stop asking envs for episode ends they cannot be told about (HAC's rules pickled to worker processes).
        """
        assert self.env is not None
        wrapped = [int(index) for index in np.flatnonzero(self._episode_end_wrapped)]
        if wrapped:
            self.env.env_method("end_episodes_at_env_goal", self._ends_episodes_at_env_goal(), indices=wrapped)

    def _ends_episodes_at_env_goal(self) -> bool:
        """Whether the hierarchy ends an episode when the env goal is reached, even if the env does not."""
        return False

    def _envs_interrupt_subgoals(self) -> bool:
        """Whether the envs may end subgoals at events (they declare ``interrupts_subgoals``, e.g. Tennis2D)."""
        assert self.env is not None
        try:
            return bool(self.env.has_attr("interrupts_subgoals") and self.env.get_attr("interrupts_subgoals")[0])
        except AttributeError:
            return False

    def _end_episode_at_interrupt(self, env_index: int) -> None:
        """
        The last budgeted top-level action of env ``env_index`` started: if the env interrupts it, that step ends
        the episode (through :class:`HierarchyEpisodeEnd`, so that the wrappers around the env see it).
        """
        assert self.env is not None
        wrapped = env_index < len(self._episode_end_wrapped) and self._episode_end_wrapped[env_index]
        if wrapped and self._interrupting_envs:
            self.env.env_method("end_episode_at_interrupt", indices=[env_index])

    def _request_episode_end(self, env_index: int, rule: EpisodeEndRule | None = None) -> None:
        """
        Ask env ``env_index`` to truncate its next step (if ``rule`` holds), so that the wrappers around it see the
        episode end; envs without :class:`HierarchyEpisodeEnd` are reset directly instead (:meth:`_reset_env`).

        :param env_index: the env
        :param rule: the condition on the step's observation (``None``: always)
        """
        assert self.env is not None
        if env_index < len(self._episode_end_wrapped) and self._episode_end_wrapped[env_index]:
            self.env.env_method("request_episode_end", rule, indices=[env_index])

    def _reset_env(self, env_index: int) -> dict[str, np.ndarray]:
        """Reset one env of the VecEnv (the hierarchy ended its episode, e.g. for the subgoal budget)."""
        assert self.env is not None
        if not self._warned_direct_reset:
            self._warned_direct_reset = True
            if env_index < len(self._episode_end_wrapped) and self._episode_end_wrapped[env_index]:
                reason = (
                    "its HierarchyEpisodeEnd wrapper did not end it (its goal check sees the env's own observation, "
                    "which differs from the one the hierarchy gets, e.g. under VecNormalize)"
                )
            else:
                reason = (
                    "the env has no HierarchyEpisodeEnd wrapper: wrap each env in sb3_hits.HierarchyEpisodeEnd "
                    "inside Monitor, e.g. make_vec_env(lambda: HierarchyEpisodeEnd(gym.make(env_id)), ...), or pass "
                    "a single env or its id"
                )
            warnings.warn(
                f"{type(self).__name__} ended an episode of env {env_index} (subgoal budget or env goal) by resetting "
                "the env itself, so wrappers around the env (Monitor's episode rows, VecNormalize, VecMonitor) do not "
                f"see that episode end: {reason}.",
                stacklevel=2,
            )
        result = self.env.env_method("reset", indices=[env_index])[0]
        observation = result[0] if isinstance(result, tuple) else result
        return {key: np.asarray(value) for key, value in observation.items()}


def with_episode_end(env: GymEnv) -> GymEnv:
    """
    A single env with :class:`HierarchyEpisodeEnd`: directly inside its ``Monitor`` if it has one (so that the
    Monitor sees the hierarchy's episode ends), else around it (SB3 then adds its Monitor outside). VecEnvs are
    returned as given.

    :param env: the env
    """
    if not isinstance(env, gym.Env) or is_wrapped(env, HierarchyEpisodeEnd):
        return env
    wrapper: Any = env
    while isinstance(wrapper, gym.Wrapper):
        if isinstance(wrapper, Monitor):
            wrapper.env = HierarchyEpisodeEnd(wrapper.env)
            return env
        wrapper = wrapper.env
    return HierarchyEpisodeEnd(env)


@dataclass
class EnvStep:
    """One env step of every env of a rollout, as the episode engine hands it to the algorithm."""

    low_observation: dict[str, np.ndarray]  # level 0's observation before the step
    scaled_actions: np.ndarray  # level 0's actions in [-1, 1]
    next_obs: dict[str, np.ndarray]  # the env's observations after the step (terminal ones before resets)
    rewards: np.ndarray
    dones: np.ndarray
    infos: list[dict[str, Any]]

    @property
    def truncated(self) -> np.ndarray:
        """Per env, whether its episode was truncated at this step (a time limit or the hierarchy's request)."""
        return np.array([info.get("TimeLimit.truncated", False) for info in self.infos], dtype=bool)

    @property
    def terminated(self) -> np.ndarray:
        """Per env, whether its episode terminated at this step (no bootstrap)."""
        return self.dones & ~self.truncated

    @property
    def interrupted(self) -> np.ndarray:
        """Per env, whether the env ended the current subgoal at an event (``info["interrupt_subgoal"]``)."""
        return subgoals_interrupted(self.infos)

    def next_observation_of(self, env_index: int) -> dict[str, np.ndarray]:
        """The env's observation after the step, of one env."""
        return {key: value[env_index] for key, value in self.next_obs.items()}
