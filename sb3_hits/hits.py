"""HiTS: hierarchical reinforcement learning with timed subgoals (Gürtler, Büchler, Martius, NeurIPS 2021)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import GymEnv

from sb3_hits.common import HierarchicalAlgorithm, RewardForm, reward_form_from
from sb3_hits.engine import EnvStep
from sb3_hits.levels import LevelEpisode, LevelTransition, Rollout
from sb3_hits.subgoals import SubgoalSpec
from sb3_hits.timed_goals import TIME_LEFT_KEY, timed_goal_observation, timed_goal_observation_space, timed_goal_reward


@dataclass
class _Segment:
    """One env's current timed subgoal and the lower level's transitions while pursuing it."""

    high_observation: dict[str, np.ndarray] = field(default_factory=dict)
    high_action: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.float32))
    delta_t: float = 0.0
    testing: bool = False
    steps: int = 0
    env_reward: float = 0.0
    low_episode: LevelEpisode = field(default_factory=LevelEpisode)


@dataclass
class _EnvState:
    """What HiTS tracks for one env of the VecEnv within an episode."""

    segment: _Segment = field(default_factory=_Segment)
    subgoals_used: int = 0
    high_episode: LevelEpisode = field(default_factory=LevelEpisode)


class _HiTSRollout(Rollout):
    """Per-env state of a HiTS rollout: arrays for the batched parts, one record per env."""

    def __init__(self, n_envs: int, subgoal_dim: int, window: int) -> None:
        super().__init__(n_envs, window)
        self.subgoal = np.zeros((n_envs, subgoal_dim), dtype=np.float32)
        self.time_left = np.zeros(n_envs, dtype=np.float64)  # <= 0: a new timed subgoal is needed
        self.testing = np.zeros(n_envs, dtype=bool)
        self.envs = [_EnvState() for _ in range(n_envs)]

    def restart(self, env_index: int) -> None:
        super().restart(env_index)
        self.envs[env_index] = _EnvState()
        self.time_left[env_index] = 0.0


# Without a budget, Δt_max = T / 10: ten full-length subgoals fill an episode. Chosen with the gradient steps below
# on an untuned timing task (benchmarks/results/own_env/table.md: T / 10 succeeds 0.97 over 4 seeds at 6e4 steps, T / 3
# 0.55 and T / 2 0.52, a budget of 10 0.78; one gradient step per env step 0 of 3 seeds); the paper's envs set
# their own in rl_zoo_hyperparams/hits.yml.
SUBGOALS_PER_EPISODE_WITHOUT_BUDGET = 10
# Gradient steps per env step of each level.
GRADIENT_STEPS_PER_ENV_STEP = 0.5


class HiTS(HierarchicalAlgorithm):
    """
    Hierarchical reinforcement learning with timed subgoals (HiTS), two levels.

    The higher level (``high``, level 1) observes the env observation and goal and emits timed subgoals
    ``(g, Δt)``; the lower level (``low``, level 0) observes its part of the state, ``g`` and the time left, and
    acts in the env for exactly ``max(1, ⌈Δt⌉)`` steps. It is rewarded 1 when the subgoal is achieved at the step
    the time runs out. Both levels are SB3 off-policy learners (:class:`~sb3_hits.fast_sac.FastSAC` by default)
    with hindsight action relabeling, testing transitions and (timed) HER.

    :param policy: ``"MultiInputPolicy"`` or a policy class used at both levels
    :param env: a goal-based env declaring ``subgoal_spec`` (or pass ``subgoal_spec``), an env id or a VecEnv
    :param subgoal_budget: timed subgoals per episode; the episode ends when they are used up. ``None`` (default):
        no budget, episodes last until the env ends them
    :param delta_t_max: Δt_max in env steps (default: T / subgoal_budget with a budget, T / 10 without)
    :param delta_t_min: Δt_min, the shortest Δt the higher level may choose
    :param subgoal_spec: the subgoal space (default: ``env.unwrapped.subgoal_spec``)
    :param high_class: SB3 off-policy class of the higher level (default: the class ``learner`` names; SAC, TD3,
        TQC, ...)
    :param low_class: SB3 off-policy class of the lower level (default: the class ``learner`` names)
    :param high_kwargs: keyword arguments of the higher level's learner, plus ``gradient_steps``,
        ``learning_starts``, ``uniform_warmup``, ``n_sampled_goal``, ``goal_selection_strategy`` and
        ``hindsight_sampling`` (default ``"copies"`` at this level: batches drawn as from a buffer holding
        ``min(k, m)`` hindsight copies per transition, so that testing penalties weigh less; see
        :class:`~sb3_hits.buffers.HindsightSampling`)
    :param low_kwargs: the same for the lower level (``hindsight_sampling`` default ``"transition"``), plus
        ``fractional_time_left`` (relabeled times left ``n - U(0, 1)``; default off)
    :param learner_kwargs: keyword arguments shared by both levels
    :param learner: the levels' learner where ``low_class`` / ``high_class`` are not given: ``"torch"``
        (:class:`~sb3_hits.fast_sac.FastSAC`) or ``"jax"`` (:class:`~sb3_hits.jax_sac.JaxSAC`, needs
        ``pip install "sb3-hits[jax]"``)
    :param high_reward: ``"goal"``: ``(0 if the env goal is achieved at the segment's end else -1) − w·Δt/Δt_max``
        (the rescaled form the paper's tuned configurations use); ``"return"``: the env rewards summed over the
        segment minus ``subgoal_cost`` (paper Eq. 4, for envs that maximise a return)
    :param delta_t_cost: w of the ``"goal"`` form
    :param subgoal_cost: c of Eq. 4
    :param testing_penalty: reward of the extra transition stored when a tested subgoal is missed
        (default: −subgoal_budget)
    :param deterministic_testing: the lower level acts deterministically while a subgoal is tested (default, as
        the paper describes); ``False`` keeps it stochastic, as the authors' released code did, so that a tested
        subgoal is also penalized when the exploring lower level misses it
    :param squash_high_critic: squash the higher level's critic to (-∞, 0); ``None`` (default): whenever its
        rewards cannot be positive, i.e. unless the env maximises a return
    :param train_freq: train every ``train_freq`` env steps (or ``(n, "step")``); ``None`` or ``(1, "episode")``
        after every finished episode
    :param max_episode_steps: T (default: from the env's registration)
    :param testing_fraction: share of tested timed subgoals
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

    _level_names: ClassVar[tuple[str, ...]] = ("low", "high")

    def __init__(
        self,
        policy: str | type,
        env: GymEnv | str | None,
        subgoal_budget: int | None = None,
        delta_t_max: float | None = None,
        delta_t_min: float = 0.0,
        subgoal_spec: SubgoalSpec | None = None,
        high_class: type[OffPolicyAlgorithm] | None = None,
        low_class: type[OffPolicyAlgorithm] | None = None,
        high_kwargs: dict[str, Any] | None = None,
        low_kwargs: dict[str, Any] | None = None,
        learner_kwargs: dict[str, Any] | None = None,
        learner: str = "torch",
        high_reward: RewardForm = "goal",
        delta_t_cost: float = 0.0,
        subgoal_cost: float = 1.0,
        testing_penalty: float | None = None,
        deterministic_testing: bool = True,
        squash_high_critic: bool | None = None,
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
            n_levels=2,
            subgoal_spec=subgoal_spec,
            level_classes=[low_class, high_class],
            level_kwargs=[low_kwargs, high_kwargs],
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
        high_reward = reward_form_from(high_reward, "high_reward", warn=_init_setup_model)
        self.subgoal_budget = subgoal_budget
        self.delta_t_min = float(delta_t_min)
        self.delta_t_max = delta_t_max
        self.high_reward = high_reward
        self.delta_t_cost = float(delta_t_cost)
        self.subgoal_cost = float(subgoal_cost)
        self.testing_penalty = testing_penalty
        self.deterministic_testing = deterministic_testing
        self.squash_high_critic = squash_high_critic
        # Checked only for new models: `load` constructs with defaults, then restores the saved settings.
        if _init_setup_model and self.return_objective and high_reward == "goal":
            raise ValueError(
                "The env maximises a return (it declares `return_objective`), so the 'goal' reward form, which "
                "rewards reaching the env goal, does not apply: pass high_reward='return' (paper Eq. 4) and "
                "high_kwargs=dict(n_sampled_goal=0) (no goals to relabel)."
            )
        if _init_setup_model and self.return_objective and squash_high_critic:
            raise ValueError(
                "squash_high_critic=True keeps the higher level's Q-values below 0, but this env maximises a return "
                "(it declares `return_objective`), so its rewards can be positive: leave squash_high_critic=None "
                "(chosen from the env) or pass False."
            )
        if _init_setup_model:
            self._resolve_time_scales()
            self._setup_model()

    def _resolve_time_scales(self) -> None:
        """Δt_max from T / budget and the testing penalty from the budget, with clear errors."""
        if self.delta_t_max is None:
            subgoals = self.subgoal_budget or SUBGOALS_PER_EPISODE_WITHOUT_BUDGET
            if self.max_episode_steps is None:
                raise ValueError(
                    f"Cannot derive delta_t_max = T / {'subgoal_budget' if self.subgoal_budget else subgoals}: the "
                    "env has no registered time limit T. Pass `delta_t_max=` (the longest Δt in env steps) or "
                    "`max_episode_steps=`."
                )
            self.delta_t_max = self.max_episode_steps / subgoals
        if self.delta_t_max < 1:
            raise ValueError(
                f"delta_t_max must be at least 1 env step, got {self.delta_t_max}. Raise delta_t_max (or T) or lower "
                "subgoal_budget."
            )
        if not 0.0 <= self.delta_t_min < self.delta_t_max:
            raise ValueError(f"delta_t_min must lie in [0, delta_t_max={self.delta_t_max}), got {self.delta_t_min}.")
        if self.testing_penalty is None:
            self.testing_penalty = -float(self.subgoal_budget if self.subgoal_budget is not None else 10)

    # ------------------------------------------------------------------ levels
    @property
    def high(self) -> OffPolicyAlgorithm:
        """The higher level's learner (level 1)."""
        return self.hierarchy_levels[1].learner

    @property
    def low(self) -> OffPolicyAlgorithm:
        """The lower level's learner (level 0)."""
        return self.hierarchy_levels[0].learner

    def _default_level_kwargs(self, level: int) -> dict[str, Any]:
        defaults: dict[str, Any] = {"gamma": 0.99 if level == 0 else 0.97}
        if level == 1 and self.defaults_version >= 2:
            defaults["hindsight_sampling"] = "copies"
        if self.defaults_version >= 3:
            defaults["gradient_steps"] = GRADIENT_STEPS_PER_ENV_STEP
        return defaults

    @property
    def squashes_high_critic(self) -> bool:
        """Whether the higher level's critic is squashed to (-∞, 0): as set, or unless the env maximises a return."""
        if self.squash_high_critic is None:
            return not self.return_objective
        return bool(self.squash_high_critic)

    def _setup_model(self) -> None:
        # Models saved by earlier versions hold the reward forms' earlier names.
        self.high_reward = reward_form_from(self.high_reward, "high_reward", warn=False)
        # ``HiTS.load(path, high_kwargs=...)`` sets these as attributes: fold them into the levels they override.
        for name, level in (("low_kwargs", 0), ("high_kwargs", 1)):
            overrides = self.__dict__.pop(name, None)
            if overrides:
                self.level_kwargs[level] = {**self.level_kwargs[level], **overrides}
        super()._setup_model()

    def _build_levels(self) -> None:
        assert self.subgoal_spec is not None and self.delta_t_max is not None
        assert isinstance(self.observation_space, spaces.Dict) and isinstance(self.action_space, spaces.Box)
        spec = self.subgoal_spec
        low_space = timed_goal_observation_space(spec, self.observation_space, self.delta_t_max)
        self._add_level(
            0,
            low_space,
            self.action_space,
            negative_critic=False,
            buffer_kwargs={"timed_goals": True, "delta_t_max": self.delta_t_max, "future_offset": 0},
        )
        high_action_space = spaces.Box(-1.0, 1.0, shape=(spec.subgoal_dim + 1,), dtype=np.float32)
        self._add_level(
            1,
            self.observation_space,
            high_action_space,
            negative_critic=self.squashes_high_critic,
            buffer_kwargs={"future_offset": 1},
        )

    def _attach_buffer_functions(self) -> None:
        super()._attach_buffer_functions()
        assert self.subgoal_spec is not None
        low, high = self.hierarchy_levels
        low.replay_buffer.subgoal_achieved_fn = self.subgoal_spec.is_achieved
        high.replay_buffer.goal_reward_fn = self.high_level_reward

    # ------------------------------------------------------------------ timed subgoals
    def decode_delta_t(self, scaled_delta_t: np.ndarray) -> np.ndarray:
        """Δt from the last component of the higher level's action in [-1, 1]: affine onto [Δt_min, Δt_max]."""
        assert self.delta_t_max is not None
        fraction = 0.5 * (np.clip(scaled_delta_t, -1.0, 1.0) + 1.0)
        return self.delta_t_min + fraction * (self.delta_t_max - self.delta_t_min)

    def encode_delta_t(self, delta_t: np.ndarray | float) -> np.ndarray:
        """Inverse of :meth:`decode_delta_t`."""
        assert self.delta_t_max is not None
        fraction = (np.asarray(delta_t, dtype=np.float64) - self.delta_t_min) / (self.delta_t_max - self.delta_t_min)
        return np.clip(2.0 * fraction - 1.0, -1.0, 1.0).astype(np.float32)

    def decode_timed_subgoal(self, scaled_action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """
        Subgoal and Δt of (a batch of) higher-level actions in [-1, 1].

        :param scaled_action: shape ``(..., subgoal_dim + 1)``
        :return: subgoals ``(..., subgoal_dim)`` and Δt ``(...)``
        """
        assert self.subgoal_spec is not None
        return self.subgoal_spec.unscale(scaled_action[..., :-1]), self.decode_delta_t(scaled_action[..., -1])

    def high_level_reward(
        self,
        achieved_goal: np.ndarray,
        desired_goal: np.ndarray,
        scaled_actions: np.ndarray,
        segment_steps: np.ndarray,
        env_reward_sum: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """
        Reward and terminal flag of higher-level transitions.

        :param achieved_goal: the env's achieved goals at the segments' ends, shape ``(n, goal_dim)``
        :param desired_goal: the env goals, shape ``(n, goal_dim)``
        :param scaled_actions: the stored higher-level actions, shape ``(n, subgoal_dim + 1)``
        :param segment_steps: env steps each segment lasted, shape ``(n,)``
        :param env_reward_sum: for ``"return"``, the actual env return of each segment; ``None`` for hindsight
            goals, where every step before the last counts −1 (the env ends the episode on success)
        :return: rewards and terminals (env goal achieved)
        """
        assert self.delta_t_max is not None
        env_rewards = self.compute_env_reward(achieved_goal, desired_goal).reshape(-1)
        success = np.isclose(env_rewards, 0.0)
        if self.high_reward == "goal":
            delta_t = self.decode_delta_t(np.asarray(scaled_actions)[..., -1]).reshape(-1)
            rewards = np.where(success, 0.0, -1.0) - self.delta_t_cost * delta_t / self.delta_t_max
        else:
            if env_reward_sum is None:
                env_reward_sum = -(np.asarray(segment_steps, dtype=np.float64).reshape(-1) - 1.0) + env_rewards
            rewards = np.asarray(env_reward_sum, dtype=np.float64) - self.subgoal_cost
        return rewards.astype(np.float32), success

    # ------------------------------------------------------------------ rollout (training)
    def _new_rollout(self) -> _HiTSRollout:
        assert self.env is not None and self.subgoal_spec is not None
        return _HiTSRollout(self.env.num_envs, self.subgoal_spec.subgoal_dim, self._stats_window_size)

    def _emit_timed_subgoals(self, env_indices: np.ndarray, observation: dict[str, np.ndarray]) -> None:
        """The higher level chooses timed subgoals for the envs whose lower level needs one."""
        rollout = self._rollout
        high_observation = self._select(observation, env_indices)
        scaled_actions = self._level_actions(1, high_observation, deterministic=False, explore=True)
        subgoals, delta_ts = self.decode_timed_subgoal(scaled_actions)
        testing = self._rng.uniform(size=len(env_indices)) < self.testing_fraction
        for row, env_index in enumerate(env_indices):
            state = rollout.envs[env_index]
            state.segment = _Segment(
                high_observation={key: value[row].copy() for key, value in high_observation.items()},
                high_action=scaled_actions[row],
                delta_t=float(delta_ts[row]),
                testing=bool(testing[row]),
            )
            state.subgoals_used += 1
            if self.budget_used(state.subgoals_used):
                self._end_episode_at_interrupt(int(env_index))
        rollout.subgoal[env_indices] = subgoals
        rollout.time_left[env_indices] = delta_ts
        rollout.testing[env_indices] = testing
        self._show_subgoals(env_indices, subgoals, delta_ts)

    def _show_subgoals(self, env_indices: np.ndarray, subgoals: np.ndarray, delta_ts: np.ndarray) -> None:
        """Pass new subgoals to envs that render them (see ``sb3_hits_envs.SubgoalRenderMixin``)."""
        if not getattr(self, "_envs_render_subgoals", None):
            return
        assert self.env is not None
        for row, env_index in enumerate(env_indices):
            self.env.env_method("show_subgoal", subgoals[row], float(delta_ts[row]), indices=[int(env_index)])

    def _setup_learn(self, *args: Any, **kwargs: Any) -> Any:
        result = super()._setup_learn(*args, **kwargs)
        assert self.env is not None
        try:
            renders = any(mode is not None for mode in self.env.get_attr("render_mode"))
            self._envs_render_subgoals = renders and self.env.has_attr("show_subgoal")
        except AttributeError:
            self._envs_render_subgoals = False
        return result

    def _low_observation(
        self, observation: np.ndarray, subgoal: np.ndarray, time_left: np.ndarray
    ) -> dict[str, np.ndarray]:
        """The lower level's (batched) observation: what :class:`~sb3_hits.wrappers.TimedGoalWrapper` shows."""
        assert self.subgoal_spec is not None and self.delta_t_max is not None
        return timed_goal_observation(self.subgoal_spec, observation, subgoal, time_left, self.delta_t_max)

    def _act(self, observation: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], np.ndarray]:
        rollout: _HiTSRollout = self._rollout
        needs_subgoal = np.flatnonzero(rollout.time_left <= 0.0)
        if len(needs_subgoal) > 0:
            self._emit_timed_subgoals(needs_subgoal, observation)
        low_observation = self._low_observation(observation["observation"], rollout.subgoal, rollout.time_left)
        deterministic = rollout.testing & self.deterministic_testing
        return low_observation, self._level_actions(0, low_observation, deterministic=deterministic, explore=True)

    def _request_budget_episode_ends(self) -> None:
        """The last subgoal's time runs out at this step: the episode ends, as a truncation the env reports."""
        rollout: _HiTSRollout = self._rollout
        for env_index in map(int, np.flatnonzero(rollout.time_left - 1.0 <= 0.0)):
            if self.budget_used(rollout.envs[env_index].subgoals_used):
                self._request_episode_end(env_index)

    def _record_step(self, step: EnvStep) -> tuple[np.ndarray, np.ndarray]:
        assert self.subgoal_spec is not None
        rollout: _HiTSRollout = self._rollout
        time_left_next = rollout.time_left - 1.0
        next_low_observation = self._low_observation(step.next_obs["observation"], rollout.subgoal, time_left_next)
        low_rewards, time_up = timed_goal_reward(
            self.subgoal_spec.is_achieved, next_low_observation["achieved_goal"], rollout.subgoal, time_left_next
        )
        # The env may end the current subgoal at an event (Tennis2D: the ball's second bounce).
        interrupted = step.interrupted & ~time_up
        terminated = step.terminated
        rollout.time_left = time_left_next
        successes = np.array(
            [info.get("is_success", reward == 0) for info, reward in zip(step.infos, step.rewards)], dtype=bool
        )
        episode_over = np.zeros(len(step.dones), dtype=bool)
        for env_index, state in enumerate(rollout.envs):
            segment = state.segment
            segment.low_episode.transitions.append(
                LevelTransition(
                    {key: value[env_index] for key, value in step.low_observation.items()},
                    {key: value[env_index] for key, value in next_low_observation.items()},
                    step.scaled_actions[env_index],
                    float(low_rewards[env_index]),
                    bool(time_up[env_index]),
                )
            )
            segment.steps += 1
            segment.env_reward += float(step.rewards[env_index])
            if not (time_up[env_index] or step.dones[env_index] or interrupted[env_index]):
                continue
            achieved = bool(low_rewards[env_index] > 0)
            self._finish_segment(
                state, step.next_observation_of(env_index), achieved, bool(time_up[env_index]), terminated[env_index]
            )
            rollout.time_left[env_index] = 0.0  # the next step starts a new timed subgoal
            if step.dones[env_index] or self.budget_used(state.subgoals_used):
                self.hierarchy_levels[1].store_episode(state.high_episode)
                episode_over[env_index] = True
        return successes, episode_over

    def _finish_segment(
        self,
        state: _EnvState,
        next_obs: dict[str, np.ndarray],
        subgoal_achieved: bool,
        time_up: bool,
        terminated: bool,
    ) -> None:
        """Store the lower level's segment and the higher level's transition(s) for it."""
        assert self.subgoal_spec is not None
        segment = state.segment
        self.hierarchy_levels[0].store_episode(segment.low_episode)  # a segment the env cut short bootstraps
        high_action = segment.high_action.copy()
        if not subgoal_achieved:
            # Hindsight action relabeling: the subgoal the lower level actually reached, at the same time.
            achieved_subgoal = self.subgoal_spec.achieved_subgoal(next_obs["observation"])
            high_action[:-1] = self.subgoal_spec.scale(achieved_subgoal)
            if not time_up:
                high_action[-1] = self.encode_delta_t(segment.steps - self._rng.uniform())
        reward, _ = self.high_level_reward(
            next_obs["achieved_goal"][None],
            next_obs["desired_goal"][None],
            high_action[None],
            np.array([segment.steps]),
            env_reward_sum=np.array([segment.env_reward]) if self.high_reward == "return" else None,
        )
        terminated = bool(terminated)
        transition = LevelTransition(
            segment.high_observation, next_obs, high_action, float(reward[0]), terminated, segment.steps
        )
        state.high_episode.transitions.append(transition)
        stats = self._rollout.stats
        if time_up:
            stats.subgoal_achieved.append(float(subgoal_achieved))
        stats.delta_t.append(segment.delta_t)
        # Only a subgoal that came due and was missed is penalized: a segment that the env ended first (its goal
        # reached, its time limit, an interruption) says nothing about the lower level.
        if segment.testing and time_up:
            assert self.testing_penalty is not None
            penalty = transition._replace(action=segment.high_action, reward=self.testing_penalty)
            stats.record_test(state.high_episode, not subgoal_achieved, penalty)

    def _completed_subgoals(self, state: tuple[np.ndarray, ...]) -> np.ndarray:
        return np.asarray(state[2]) - 1  # the timed subgoals emitted, but the current one

    def started_subgoal(
        self, state: tuple[np.ndarray, ...], previous: tuple[np.ndarray, ...] | None
    ) -> tuple[np.ndarray, float | None] | None:
        if previous is not None and state[2][0] == previous[2][0]:
            return None
        # predict returns the time left after this step: the subgoal is due in that + 1 steps.
        return state[0][0], float(state[1][0]) + 1.0

    # ------------------------------------------------------------------ acting (evaluation)
    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """
        Env actions of the hierarchy; ``state`` carries each env's timed subgoal between calls.

        ``predict`` cannot end an env's episode, so once the subgoal budget is used up the higher level keeps
        emitting timed subgoals; ``state[2]`` counts them, :meth:`budget_exhausted` says when the budget is used
        up, and :func:`sb3_hits.evaluation.evaluate_hierarchy` ends episodes there as training does.

        :param observation: the env's Dict observation (one env or a batch from a VecEnv)
        :param state: ``(subgoal, time_left, subgoals_used)`` as returned by the previous call, or ``None``
        :param episode_start: per env, whether its episode just started (drops its timed subgoal)
        :param deterministic: mean actions at both levels (no random actions)
        :return: env actions and the new state
        """
        assert self.subgoal_spec is not None and self.delta_t_max is not None
        batch, vectorized = self._batch_observation(observation)
        n_envs = len(batch["observation"])
        if state is None:
            subgoal = np.zeros((n_envs, self.subgoal_spec.subgoal_dim), dtype=np.float32)
            time_left = np.zeros(n_envs, dtype=np.float64)
            subgoals_used = np.zeros(n_envs, dtype=np.int64)
        else:
            subgoal, time_left = np.array(state[0], dtype=np.float32), np.array(state[1], dtype=np.float64)
            subgoals_used = np.array(state[2], dtype=np.int64)
        if episode_start is not None:
            starting = np.asarray(episode_start, dtype=bool).reshape(-1)
            time_left[starting] = 0.0
            subgoals_used[starting] = 0
        needs_subgoal = np.flatnonzero(time_left <= 0.0)
        if len(needs_subgoal) > 0:
            high_actions = self._level_actions(
                1, self._select(batch, needs_subgoal), deterministic=deterministic, explore=False
            )
            subgoal[needs_subgoal], time_left[needs_subgoal] = self.decode_timed_subgoal(high_actions)
            subgoals_used[needs_subgoal] += 1
        low_observation = self._low_observation(batch["observation"], subgoal, time_left)
        scaled = self._level_actions(0, low_observation, deterministic=deterministic, explore=False)
        actions = self._env_actions(scaled)
        new_state = (subgoal, time_left - 1.0, subgoals_used)
        if not vectorized:
            actions = actions[0]
        return actions, new_state


__all__ = ["TIME_LEFT_KEY", "HiTS"]
