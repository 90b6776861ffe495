"""HAC: hierarchical actor-critic (Levy et al., ICLR 2019) with the changes of Gürtler et al. (2021)."""

from __future__ import annotations

import math
import pickle
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_hits.common import HierarchicalAlgorithm, RewardForm, reward_form_from
from sb3_hits.engine import EnvStep
from sb3_hits.levels import LevelEpisode, LevelTransition, Rollout
from sb3_hits.subgoals import SubgoalSpec
from sb3_hits.wrappers import EpisodeEndRule


class _HACRollout(Rollout):
    """Per-env state of an N-level HAC rollout."""

    def __init__(self, n_envs: int, n_levels: int, subgoal_dim: int, window: int) -> None:
        super().__init__(n_envs, window)
        # goals[:, i] is the subgoal level i (< top) pursues, emitted by level i + 1.
        self.goals = np.zeros((n_envs, n_levels - 1, subgoal_dim), dtype=np.float32)
        self.counts = np.zeros((n_envs, n_levels), dtype=np.int64)  # actions of level i under its current goal
        self.testing = np.zeros((n_envs, n_levels - 1), dtype=bool)
        self.needs_goal = np.ones((n_envs, n_levels - 1), dtype=bool)
        # Per env and level >= 1: the observation and action at which its current action started.
        self.start_obs: list[list[dict[str, np.ndarray] | None]] = [[None] * n_levels for _ in range(n_envs)]
        self.actions = np.zeros((n_envs, n_levels, subgoal_dim), dtype=np.float32)
        self.episodes = [[LevelEpisode() for _ in range(n_levels)] for _ in range(n_envs)]
        # Env reward summed since the top level's current action began (the "return" top-level reward).
        self.top_env_reward = np.zeros(n_envs)

    def restart(self, env_index: int) -> None:
        super().restart(env_index)
        self.needs_goal[env_index] = True
        self.counts[env_index] = 0
        self.testing[env_index] = False


class HAC(HierarchicalAlgorithm):
    """
    Hierarchical actor-critic with ``n_levels`` levels.

    Level 0 acts in the env; level ``i > 0`` emits subgoals (no time) for level ``i - 1``, which gets at most
    ``max_actions`` actions to reach each and returns early when it does (or when a higher level's goal is
    reached). Rewards are 0 on achievement and −1 otherwise at every level, with hindsight action relabeling,
    subgoal testing (penalty: minus the tested level's own number of actions per goal, bootstrapped), HER from
    strictly later transitions, log-sigmoid critics and SAC by default (Gürtler et al.'s changes to Levy et al.'s
    HAC). The discount is 0.99 below the top and 0.97 at the top. ``time_in_subgoal=True`` gives HAC+time.

    :param policy: ``"MultiInputPolicy"`` or a policy class used at every level
    :param env: a goal-based env declaring ``subgoal_spec`` (or pass ``subgoal_spec``), an env id or a VecEnv
    :param n_levels: number of levels (at least 2)
    :param subgoal_budget: subgoals the top level may emit per episode (the episode then ends); ``None``: no budget
    :param max_actions: H, actions a level below the top gets per subgoal; one value or one per level (lowest
        first, ``n_levels - 1`` values). Default: ``(T / subgoal_budget) ** (1 / (n_levels - 1))``
    :param subgoal_spec: the subgoal space (default: ``env.unwrapped.subgoal_spec``)
    :param time_in_subgoal: HAC+time: the last entry of ``observation["observation"]`` must be the episode time
        ``2·step/T − 1``; it joins the subgoal, achieved only within one step of the desired time
    :param level_classes: SB3 off-policy class per level (lowest first); default (or a ``None`` entry): the class
        ``learner`` names
    :param level_kwargs: learner keyword arguments per level (lowest first); see :class:`HierarchicalAlgorithm`
    :param learner_kwargs: keyword arguments shared by every level
    :param learner: the levels' learner where ``level_classes`` does not give one: ``"torch"``
        (:class:`~sb3_hits.fast_sac.FastSAC`) or ``"jax"`` (:class:`~sb3_hits.jax_sac.JaxSAC`, needs
        ``pip install "sb3-hits[jax]"``)
    :param testing_penalty: reward of a missed tested subgoal (default: minus the actions the tested level may
        take under its own goal: the subgoal budget at the top, ``max_actions`` below it; −10 without a budget)
    :param deterministic_testing: the levels below a tested subgoal act deterministically (default, as the paper
        describes); ``False`` keeps them stochastic, as the authors' released code did
    :param top_reward: ``"goal"``: 0 when the env goal is reached, else −1 (Levy's HAC); ``"return"``: the env
        rewards summed over the top level's action minus ``subgoal_cost`` (paper Eq. 4, for envs that maximise a
        return such as Ball in cup; the top level then never reaches a goal, gets no hindsight goals and an
        unsquashed critic)
    :param subgoal_cost: c of the ``"return"`` top-level reward
    :param train_freq: train every ``train_freq`` env steps (or ``(n, "step")``); ``None`` or ``(1, "episode")``
        after every finished episode
    :param max_episode_steps: T (default: from the env's registration)
    :param testing_fraction: share of tested subgoals
    :param random_action_fraction: share of uniform random actions at each level during training
    :param hindsight_goal_filter: mask of achieved goals the top level's HER may use (default: the env's
        ``hindsight_goal_filter`` if it has one)
    :param stats_window_size: window of the rollout logs
    :param tensorboard_log: TensorBoard log folder
    :param verbose: verbosity
    :param seed: seed
    :param device: PyTorch device
    :param _init_setup_model: build the levels at construction
    """

    def __init__(
        self,
        policy: str | type,
        env: GymEnv | str | None,
        n_levels: int = 2,
        subgoal_budget: int | None = 10,
        max_actions: int | list[int] | None = None,
        subgoal_spec: SubgoalSpec | None = None,
        time_in_subgoal: bool = False,
        level_classes: list[type[OffPolicyAlgorithm] | None] | None = None,
        level_kwargs: list[dict[str, Any] | None] | None = None,
        learner_kwargs: dict[str, Any] | None = None,
        learner: str = "torch",
        testing_penalty: float | None = None,
        deterministic_testing: bool = True,
        top_reward: RewardForm = "goal",
        subgoal_cost: float = 1.0,
        train_freq: int | tuple[int, str] | None = None,
        max_episode_steps: int | None = None,
        testing_fraction: float = 0.3,
        random_action_fraction: float = 0.05,
        hindsight_goal_filter: Callable[[np.ndarray], np.ndarray] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        super().__init__(
            policy,
            env,
            n_levels=n_levels,
            subgoal_spec=subgoal_spec,
            level_classes=level_classes,
            level_kwargs=level_kwargs,
            learner_kwargs=learner_kwargs,
            learner=learner,
            train_freq=train_freq,
            max_episode_steps=max_episode_steps,
            testing_fraction=testing_fraction,
            random_action_fraction=random_action_fraction,
            hindsight_goal_filter=hindsight_goal_filter,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=_init_setup_model,
        )
        if subgoal_budget is not None and subgoal_budget < 1:
            raise ValueError(f"subgoal_budget must be at least 1 (or None for no budget), got {subgoal_budget}.")
        self.subgoal_budget = subgoal_budget
        self.max_actions = max_actions
        self.time_in_subgoal = time_in_subgoal
        self.testing_penalty = testing_penalty
        self.deterministic_testing = deterministic_testing
        self.top_reward = reward_form_from(top_reward, "top_reward", warn=_init_setup_model)
        self.subgoal_cost = float(subgoal_cost)
        # Checked only for new models: `load` constructs with defaults, then restores the saved settings.
        if _init_setup_model and self.return_objective and top_reward == "goal":
            raise ValueError(
                "HAC's top level is rewarded for reaching the env goal, but this env maximises a return (it declares "
                "`return_objective`): pass top_reward='return' (the paper's Eq. 4 variant of HAC)."
            )
        if _init_setup_model:
            self._resolve_horizons()
            self._setup_model()

    @property
    def _level_names(self) -> tuple[str, ...]:  # type: ignore[override]
        return tuple(
            "low" if level == 0 else ("high" if level == self.n_levels - 1 else f"level_{level}")
            for level in range(self.n_levels)
        )

    def _resolve_horizons(self) -> None:
        """H per level below the top, the time-augmented subgoal spec, with clear errors."""
        below_top = self.n_levels - 1
        if self.max_actions is None:
            if self.subgoal_budget is None or self.max_episode_steps is None:
                raise ValueError(
                    "Cannot derive max_actions from T / subgoal_budget: pass `max_actions=` (and "
                    "`max_episode_steps=` if the env has no registered time limit)."
                )
            per_level = (self.max_episode_steps / self.subgoal_budget) ** (1.0 / below_top)
            self.max_actions = [max(1, math.ceil(per_level - 1e-9))] * below_top
        elif isinstance(self.max_actions, int):
            self.max_actions = [self.max_actions] * below_top
        self.max_actions = [int(horizon) for horizon in self.max_actions]
        if len(self.max_actions) != below_top or min(self.max_actions) < 1:
            raise ValueError(
                f"max_actions needs {below_top} positive value(s), one per level below the top; got {self.max_actions}."
            )
        if self.time_in_subgoal:
            if self.max_episode_steps is None:
                raise ValueError("HAC+time needs T: pass `max_episode_steps=`.")
            self.subgoal_spec = with_time_dimension(self._base_spec(), self.max_episode_steps)

    def _base_spec(self) -> SubgoalSpec:
        assert self.subgoal_spec is not None
        return self.subgoal_spec

    def _default_level_kwargs(self, level: int) -> dict[str, Any]:
        if self.defaults_version < 2:
            return {"gamma": 0.98}
        return {"gamma": 0.97 if level == self.n_levels - 1 else 0.99, "hindsight_sampling": "copies"}

    def _setup_model(self) -> None:
        # Models saved by earlier versions hold the reward forms' earlier names.
        self.top_reward = reward_form_from(self.top_reward, "top_reward", warn=False)
        super()._setup_model()

    def _squashes_critic(self, level: int) -> bool:
        """Log-sigmoid critics where rewards are ≤ 0: every level, but a top level rewarded with the env return."""
        return not (level == self.n_levels - 1 and self.top_reward == "return")

    def _build_levels(self) -> None:
        assert self.subgoal_spec is not None
        assert isinstance(self.observation_space, spaces.Dict) and isinstance(self.action_space, spaces.Box)
        for level in range(self.n_levels):
            observation_space = self._level_observation_space(level)
            if level == 0:
                action_space = self.action_space
            else:
                action_space = spaces.Box(-1.0, 1.0, shape=(self.subgoal_spec.subgoal_dim,), dtype=np.float32)
            # Hindsight goals from strictly later transitions (the transition's own next state is its achieved goal).
            buffer_kwargs = {"future_offset": 1 if self.defaults_version >= 2 else 0}
            self._add_level(level, observation_space, action_space, self._squashes_critic(level), buffer_kwargs)

    def _level_observation_space(self, level: int) -> spaces.Dict:
        assert isinstance(self.observation_space, spaces.Dict) and self.subgoal_spec is not None
        if level == self.n_levels - 1:
            return self.observation_space
        flat = self.observation_space["observation"]
        assert isinstance(flat, spaces.Box)
        low_obs = self.subgoal_spec.low_observation(np.zeros(flat.shape, dtype=np.float32))
        goal_space = spaces.Box(-np.inf, np.inf, shape=(self.subgoal_spec.subgoal_dim,), dtype=np.float32)
        return spaces.Dict(
            {
                "observation": spaces.Box(-np.inf, np.inf, shape=low_obs.shape, dtype=np.float32),
                "achieved_goal": goal_space,
                "desired_goal": goal_space,
            }
        )

    def _attach_buffer_functions(self) -> None:
        super()._attach_buffer_functions()
        for index, level in enumerate(self.hierarchy_levels):
            is_top = index == self.n_levels - 1
            level.replay_buffer.goal_reward_fn = self._top_reward if is_top else self._subgoal_reward
        if self.top_reward == "return":
            self.hierarchy_levels[-1].replay_buffer.her_ratio = 0.0  # no env goal to relabel

    def _subgoal_reward(
        self, achieved: np.ndarray, goal: np.ndarray, actions: np.ndarray, steps: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        assert self.subgoal_spec is not None
        success = self.subgoal_spec.is_achieved(achieved, goal)
        return np.where(success, 0.0, -1.0).astype(np.float32), success

    def _top_reward(
        self, achieved: np.ndarray, goal: np.ndarray, actions: np.ndarray, steps: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        success = np.isclose(self.compute_env_reward(achieved, goal).reshape(-1), 0.0)
        return np.where(success, 0.0, -1.0).astype(np.float32), success

    # ------------------------------------------------------------------ observations
    def level_observation(
        self, level: int, observation: dict[str, np.ndarray], goals: np.ndarray | None
    ) -> dict[str, np.ndarray]:
        """
        Batched observation of one level.

        :param level: the level
        :param observation: the env's batched observation
        :param goals: for levels below the top, their subgoals, shape ``(n, subgoal_dim)``
        :return: the level's Dict observation
        """
        if level == self.n_levels - 1:
            return observation
        assert self.subgoal_spec is not None and goals is not None
        return {
            "observation": self.subgoal_spec.low_observation(observation["observation"]),
            "achieved_goal": self.subgoal_spec.achieved_subgoal(observation["observation"]),
            "desired_goal": np.asarray(goals, dtype=np.float32),
        }

    def _goals_achieved(
        self, observation: dict[str, np.ndarray], goals: np.ndarray, include_top: bool = True
    ) -> np.ndarray:
        """
        Per env and level, whether the level's goal holds in ``observation``; shape ``(n, n_levels)``.

        :param observation: the env's batched observation
        :param goals: the subgoals of the levels below the top, shape ``(n, n_levels - 1, subgoal_dim)``
        :param include_top: check the env goal too (``predict`` skips it: the env ends the episode on success)
        """
        assert self.subgoal_spec is not None
        achieved_subgoal = self.subgoal_spec.achieved_subgoal(observation["observation"])
        below = self.subgoal_spec.is_achieved(achieved_subgoal[:, None, :], goals)
        top = np.zeros(len(goals), dtype=bool)
        if include_top and self.top_reward == "goal":
            rewards = self.compute_env_reward(observation["achieved_goal"], observation["desired_goal"])
            top = np.isclose(rewards.reshape(-1), 0.0)
        return np.concatenate([np.asarray(below), top[:, None]], axis=1)

    def _horizon(self, level: int) -> float:
        """Actions a level may take under one goal (the top: the subgoal budget)."""
        if level == self.n_levels - 1:
            return math.inf if self.subgoal_budget is None else self.subgoal_budget
        assert isinstance(self.max_actions, list)
        return self.max_actions[level]

    # ------------------------------------------------------------------ rollout (training)
    def _new_rollout(self) -> _HACRollout:
        assert self.env is not None and self.subgoal_spec is not None
        return _HACRollout(self.env.num_envs, self.n_levels, self.subgoal_spec.subgoal_dim, self._stats_window_size)

    def _emit_subgoals(
        self,
        observation: dict[str, np.ndarray],
        explore: bool,
        rollout: _HACRollout | _PredictState,
        deterministic: bool = False,
    ) -> None:
        """
        Top-down, every level whose lower level needs a goal emits one.

        :param observation: the env's batched observation
        :param explore: training (random actions, subgoal testing; ``rollout`` is the training rollout) or
            evaluation (``rollout`` is the state carried by ``predict``)
        :param rollout: the training rollout or the state carried by ``predict``
        :param deterministic: in evaluation, mean actions
        """
        assert self.subgoal_spec is not None
        for level in range(self.n_levels - 1, 0, -1):
            env_indices = np.flatnonzero(rollout.needs_goal[:, level - 1])
            if len(env_indices) == 0:
                continue
            level_goals = None if level == self.n_levels - 1 else rollout.goals[env_indices, level]
            level_obs = self.level_observation(level, self._select(observation, env_indices), level_goals)
            under_test = self._testing_mask(rollout, env_indices, level)
            greedy = under_test & self.deterministic_testing if explore else deterministic
            scaled = self._level_actions(level, level_obs, deterministic=greedy, explore=explore)
            rollout.goals[env_indices, level - 1] = self.subgoal_spec.unscale(scaled)
            rollout.needs_goal[env_indices, level - 1] = False
            rollout.counts[env_indices, level - 1] = 0
            if explore:
                tested = self._rng.uniform(size=len(env_indices)) < self.testing_fraction
                # A subgoal emitted while a subgoal above it is tested is tested too (nested testing).
                assert isinstance(rollout, _HACRollout)
                rollout.testing[env_indices, level - 1] = tested | under_test
                rollout.actions[env_indices, level] = scaled
                if level == self.n_levels - 1:
                    rollout.top_env_reward[env_indices] = 0.0
                    self._end_last_top_actions_at_interrupt(rollout, env_indices)
                for row, env_index in enumerate(env_indices):
                    rollout.start_obs[env_index][level] = {key: value[row].copy() for key, value in level_obs.items()}

    @staticmethod
    def _testing_mask(rollout: _HACRollout | _PredictState, env_indices: np.ndarray, level: int) -> np.ndarray:
        """Per env, whether any subgoal above ``level`` (including its own goal) is being tested."""
        if level >= rollout.testing.shape[1]:
            return np.zeros(len(env_indices), dtype=bool)
        return np.asarray(rollout.testing[env_indices, level:].any(axis=1))

    def _end_last_top_actions_at_interrupt(self, rollout: _HACRollout, env_indices: np.ndarray) -> None:
        """Where the top level's last budgeted action starts, an interruption by the env ends the episode."""
        top = self.n_levels - 1
        for env_index in env_indices[self.budget_used(rollout.counts[env_indices, top] + 1)]:
            self._end_episode_at_interrupt(int(env_index))

    def _act(self, observation: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], np.ndarray]:
        rollout: _HACRollout = self._rollout
        self._emit_subgoals(observation, explore=True, rollout=rollout)
        low_obs = self.level_observation(0, observation, rollout.goals[:, 0])
        deterministic = self._testing_mask(rollout, np.arange(len(rollout.goals)), 0) & self.deterministic_testing
        return low_obs, self._level_actions(0, low_obs, deterministic=deterministic, explore=True)

    def _record_step(self, step: EnvStep) -> tuple[np.ndarray, np.ndarray]:
        rollout: _HACRollout = self._rollout
        next_low_obs = self.level_observation(0, step.next_obs, rollout.goals[:, 0])
        achieved = self._goals_achieved(step.next_obs, rollout.goals)
        # The env may end the top level's current action at an event (Tennis2D: the ball's second bounce).
        interrupted = step.interrupted
        rollout.top_env_reward += step.rewards
        episode_over = np.zeros(len(step.dones), dtype=bool)
        for env_index in range(len(step.dones)):
            transition = LevelTransition(
                {key: value[env_index] for key, value in step.low_observation.items()},
                {key: value[env_index] for key, value in next_low_obs.items()},
                step.scaled_actions[env_index],
                0.0 if achieved[env_index, 0] else -1.0,
                bool(achieved[env_index, 0]),
            )
            episode_over[env_index] = self._complete_actions(
                env_index,
                transition,
                step.next_observation_of(env_index),
                achieved[env_index],
                bool(step.dones[env_index]),
                interrupted[env_index],
            )
        return achieved[:, -1], episode_over

    def _completed_subgoals(self, state: tuple[np.ndarray, ...]) -> np.ndarray:
        return np.asarray(state[1])[:, -1]  # the top level's completed actions

    def started_subgoal(
        self, state: tuple[np.ndarray, ...], previous: tuple[np.ndarray, ...] | None
    ) -> tuple[np.ndarray, float | None] | None:
        # Level 0's action count restarts with a new subgoal; predict then counts this action.
        return (state[0][0, 0], None) if state[1][0, 0] == 1 else None

    def _ends_episodes_at_env_goal(self) -> bool:
        return self.top_reward == "goal"

    def _check_episode_end_requests(self) -> None:
        super()._check_episode_end_requests()
        assert self.env is not None
        if isinstance(self.env.unwrapped, DummyVecEnv) or not self._episode_end_wrapped.any():
            return
        try:
            pickle.dumps(self.subgoal_spec)
        except (pickle.PicklingError, AttributeError, TypeError) as error:
            self._episode_end_wrapped[:] = False
            warnings.warn(
                f"HAC cannot send its episode-end rules to the env processes: the subgoal spec does not pickle "
                f"({error}); episodes the hierarchy ends are reset directly. Give SubgoalSpec a module-level "
                "achieved_subgoal_fn (or indices) to keep Monitor and VecNormalize informed.",
                stacklevel=3,
            )

    def _request_budget_episode_ends(self) -> None:
        """
        Where the top level's last budgeted action is under way, ask the env to end the episode at this step if
        the step completes it (see :class:`EpisodeEndRule`). Episodes ended by the env goal need no request: the
        wrapper was told at the start of ``learn``.
        """
        rollout: _HACRollout = self._rollout
        top = self.n_levels - 1
        env_goal = self._ends_episodes_at_env_goal()
        for env_index in map(int, np.flatnonzero(self.budget_used(rollout.counts[:, top] + 1))):
            counts = rollout.counts[env_index]
            exhausted = tuple(bool(counts[level] + 1 >= self._horizon(level)) for level in range(self.n_levels))
            rule = EpisodeEndRule(self.subgoal_spec, rollout.goals[env_index].copy(), exhausted, env_goal)
            self._request_episode_end(env_index, rule)

    def _complete_actions(
        self,
        env_index: int,
        low_transition: LevelTransition,
        next_obs: dict[str, np.ndarray],
        achieved: np.ndarray,
        env_done: bool,
        interrupted: bool = False,
    ) -> bool:
        """
        Record level 0's transition and, bottom-up, every higher-level action that the step completed.

        :param env_index: the env
        :param low_transition: level 0's transition of this step
        :param next_obs: the env's observation after the step
        :param achieved: per level, whether its goal holds after the step
        :param env_done: the env ended its episode
        :param interrupted: the env ended the top level's current action (every level below it finishes)
        :return: whether the episode is over (env done, top-level goal reached or budget used up)
        """
        assert self.subgoal_spec is not None
        rollout: _HACRollout = self._rollout
        episodes = rollout.episodes[env_index]
        episodes[0].transitions.append(low_transition)
        rollout.counts[env_index, 0] += 1
        level = 0
        finished = self._level_finished(env_index, 0, achieved, env_done, interrupted)
        while finished:
            # Level `level` is done with its goal: store its HER episode.
            self.hierarchy_levels[level].store_episode(episodes[level])
            episodes[level] = LevelEpisode()
            if level == self.n_levels - 1:
                return True
            rollout.needs_goal[env_index, level] = True
            parent = level + 1
            self._record_parent_transition(env_index, parent, next_obs, achieved)
            rollout.counts[env_index, parent] += 1
            level = parent
            finished = self._level_finished(env_index, level, achieved, env_done, interrupted)
        return False

    def _level_finished(
        self, env_index: int, level: int, achieved: np.ndarray, env_done: bool, interrupted: bool = False
    ) -> bool:
        """Whether level ``level`` is done with its current goal after this step."""
        rollout: _HACRollout = self._rollout
        cut = env_done or (interrupted and level < self.n_levels - 1)
        return bool(cut or achieved[level:].any() or rollout.counts[env_index, level] >= self._horizon(level))

    def _record_parent_transition(
        self, env_index: int, parent: int, next_obs: dict[str, np.ndarray], achieved: np.ndarray
    ) -> None:
        """The action of level ``parent`` (a subgoal for ``parent - 1``) ended: hindsight action relabeling."""
        assert self.subgoal_spec is not None
        rollout: _HACRollout = self._rollout
        child = parent - 1
        start_obs = rollout.start_obs[env_index][parent]
        assert start_obs is not None
        goal_of_parent = None if parent == self.n_levels - 1 else rollout.goals[[env_index], parent]
        next_parent_obs = self.level_observation(parent, {k: v[None] for k, v in next_obs.items()}, goal_of_parent)
        next_parent_obs = {key: value[0] for key, value in next_parent_obs.items()}
        subgoal_reached = bool(achieved[child])
        original_action = rollout.actions[env_index, parent].copy()
        action = original_action
        if not subgoal_reached:
            action = self.subgoal_spec.scale(self.subgoal_spec.achieved_subgoal(next_obs["observation"]))
        reward = 0.0 if achieved[parent] else -1.0
        if parent == self.n_levels - 1 and self.top_reward == "return":
            reward = float(rollout.top_env_reward[env_index]) - self.subgoal_cost
        episode = rollout.episodes[env_index][parent]
        transition = LevelTransition(start_obs, next_parent_obs, action, reward, bool(achieved[parent]))
        episode.transitions.append(transition)
        rollout.stats.subgoal_achieved.append(float(subgoal_reached))
        # Only a tested subgoal whose level used all its actions without reaching it is penalized: a child cut
        # short (a goal above reached, the env's episode over, an interruption) says nothing about the child.
        missed = not achieved[child:].any() and rollout.counts[env_index, child] >= self._horizon(child)
        if rollout.testing[env_index, child] and (missed or subgoal_reached):
            penalty = transition._replace(action=original_action, reward=self._testing_penalty(parent))
            rollout.stats.record_test(episode, bool(missed), penalty)
        rollout.testing[env_index, child] = False

    def _testing_penalty(self, level: int) -> float:
        """Reward of a missed tested subgoal of ``level``: as given, else minus its own actions per goal."""
        if self.testing_penalty is not None:
            return float(self.testing_penalty)
        if self.defaults_version < 2:
            return -float(self._horizon(level - 1))  # earlier versions: the child's horizon
        horizon = self._horizon(level)
        return -float(horizon) if math.isfinite(horizon) else -10.0

    # ------------------------------------------------------------------ acting (evaluation)
    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """
        Env actions of the hierarchy; ``state`` carries each env's subgoals and action counts between calls.

        :param observation: the env's Dict observation (one env or a batch from a VecEnv)
        :param state: ``(goals, counts)`` as returned by the previous call, or ``None`` at the start
        :param episode_start: per env, whether its episode just started
        :param deterministic: mean actions at every level
        :return: env actions and the new state
        """
        assert self.subgoal_spec is not None
        batch, vectorized = self._batch_observation(observation)
        n_envs = len(batch["observation"])
        below = self.n_levels - 1
        if state is None:
            goals = np.zeros((n_envs, below, self.subgoal_spec.subgoal_dim), dtype=np.float32)
            counts = np.zeros((n_envs, self.n_levels), dtype=np.int64)
            needs_goal = np.ones((n_envs, below), dtype=bool)
        else:
            goals, counts, needs_goal = (np.array(part) for part in state)
        if episode_start is not None:
            starting = np.asarray(episode_start, dtype=bool).reshape(-1)
            needs_goal[starting] = True
            counts[starting] = 0
        # A level whose goal holds now, or that used its actions, hands control back up.
        achieved = self._goals_achieved(batch, goals, include_top=False)
        for level in range(below):
            done_here = ~needs_goal[:, level] & (
                achieved[:, level:].any(axis=1) | (counts[:, level] >= self._horizon(level))
            )
            counts[done_here, level + 1] += 1
            needs_goal[done_here, : level + 1] = True
        view = _PredictState(goals, counts, needs_goal, np.zeros(needs_goal.shape, dtype=bool))
        self._emit_subgoals(batch, explore=False, rollout=view, deterministic=deterministic)
        low_obs = self.level_observation(0, batch, goals[:, 0])
        actions = self._env_actions(self._level_actions(0, low_obs, deterministic=deterministic, explore=False))
        counts[:, 0] += 1
        if not vectorized:
            actions = actions[0]
        return actions, (goals, counts, needs_goal)


@dataclass
class _PredictState:
    """The part of a rollout that :meth:`HAC.predict` carries in SB3's ``state``."""

    goals: np.ndarray
    counts: np.ndarray
    needs_goal: np.ndarray
    testing: np.ndarray  # never tested in evaluation


def with_time_dimension(spec: SubgoalSpec, max_episode_steps: int) -> SubgoalSpec:
    """
    HAC+time's subgoal: the spec's subgoal plus the episode time, the last entry of ``observation["observation"]``
    (``2·step/T − 1``), achieved within one step of the desired time.

    :param spec: the spatial subgoal spec (built from ``indices``)
    :param max_episode_steps: T
    :return: the extended spec
    """
    if spec.indices is None:
        raise ValueError("HAC+time extends index-based subgoal specs; give the spec `indices`.")
    space = spaces.Box(
        np.append(spec.space.low, -1.0).astype(np.float32), np.append(spec.space.high, 1.0).astype(np.float32)
    )
    one_step = 2.0 / max_episode_steps
    return SubgoalSpec(
        space,
        thresholds=[*spec.thresholds.tolist(), 1.5 * one_step],
        groups=[*spec.groups, [spec.subgoal_dim]],
        indices=[*spec.indices.tolist(), -1],
        low_observation_indices=None if spec.low_observation_indices is None else spec.low_observation_indices.tolist(),
    )


__all__ = ["HAC", "with_time_dimension"]
