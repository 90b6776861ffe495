"""What HiTS and HAC share: levels built from SB3 off-policy learners, how they act, train and are saved."""

from __future__ import annotations

import copy
import inspect
import io
import math
import pathlib
import warnings
from collections.abc import Iterable
from typing import Any, ClassVar, Literal, TypeVar, cast

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.save_util import load_from_pkl, save_to_pkl
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback
from stable_baselines3.common.utils import is_vectorized_observation
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from sb3_hits import checks
from sb3_hits.buffers import (
    DEPRECATED_SAMPLING_OPTIONS,
    SAMPLING_OPTIONS,
    GoalFilterFn,
    HierarchicalReplayBuffer,
    deprecated_sampling_flags,
    hindsight_sampling_from,
)
from sb3_hits.engine import EpisodeEngine, with_episode_end
from sb3_hits.fast_sac import FastSAC
from sb3_hits.levels import Level
from sb3_hits.policies import obs_to_tensor, resolve_level_policy
from sb3_hits.subgoals import SubgoalSpec, check_goal_observation_space

SelfHierarchical = TypeVar("SelfHierarchical", bound="HierarchicalAlgorithm")

RewardForm = Literal["goal", "return"]
# Names of the reward forms in earlier versions, still accepted with a deprecation warning.
DEPRECATED_REWARD_FORMS = {"released": "goal", "summed": "return"}


def reward_form_from(value: str, parameter: str, warn: bool = True) -> RewardForm:
    """
    A higher level's reward form, ``"goal"`` or ``"return"``, from its current or earlier name.

    :param value: the given form
    :param parameter: the parameter's name, for the messages
    :param warn: warn about an earlier name (models loaded from earlier versions do not)
    """
    if value in DEPRECATED_REWARD_FORMS:
        new = DEPRECATED_REWARD_FORMS[value]
        if warn:
            warnings.warn(f"{parameter}={value!r} is deprecated: use {parameter}={new!r}.", DeprecationWarning, 3)
        return cast(RewardForm, new)
    if value not in ("goal", "return"):
        raise ValueError(
            f"{parameter} must be 'goal' ((0 if the env goal is reached else -1), minus a cost per subgoal) or "
            f"'return' (the env rewards summed over the subgoal, minus a cost), got {value!r}."
        )
    return cast(RewardForm, value)


# Keys of a level's kwargs that the hierarchy consumes instead of passing them to the learner.
HIERARCHY_LEVEL_KEYS = (
    "gradient_steps",
    "learning_starts",
    "n_sampled_goal",
    "goal_selection_strategy",
    *SAMPLING_OPTIONS,
    *DEPRECATED_SAMPLING_OPTIONS,
    "uniform_warmup",
)

# Learner arguments that only act inside SB3's own rollout loop, which a hierarchy never runs: refused, with why.
ROLLOUT_LOOP_KEYS = {
    "train_freq": "the hierarchy trains its levels itself: pass `train_freq` to the algorithm, not to a level",
    "sde_sample_freq": "gSDE noise is resampled in SB3's rollout loop, which a hierarchy does not run",
    "use_sde_at_warmup": "before `learning_starts` a level acts as its `uniform_warmup` says",
}

# Version of the algorithms' defaults. Models saved by earlier versions carry no version and are rebuilt with the
# defaults they were trained with (version 1: HAC's γ 0.98 and penalty −H of the child, HER goals including a
# transition's own at HAC's levels, SB3's hindsight draw everywhere; version 2: HiTS's 1 gradient step per env
# step at each level).
DEFAULTS_VERSION = 3

# `learner=` of the hierarchies: the class of every level whose class is not given.
LEARNERS = ("torch", "jax")


def learner_class_named(learner: str) -> type[OffPolicyAlgorithm]:
    """
    The level learner class a hierarchy's ``learner`` names: ``"torch"`` (:class:`~sb3_hits.fast_sac.FastSAC`) or
    ``"jax"`` (:class:`~sb3_hits.jax_sac.JaxSAC`, needs the ``jax`` extra).

    :param learner: ``"torch"`` or ``"jax"``
    """
    if learner == "torch":
        return FastSAC
    if learner == "jax":
        try:
            from sb3_hits.jax_sac import JaxSAC
        except ImportError as error:
            raise ImportError(
                f'learner="jax" needs JAX and SBX, which are not installed ({error}): pip install "sb3-hits[jax]".'
            ) from error
        return JaxSAC
    raise ValueError(f"learner={learner!r} is not one of {LEARNERS}: 'torch' (FastSAC) or 'jax' (JaxSAC).")


DEFAULT_LEVEL_KWARGS: dict[str, Any] = {
    "learning_rate": 3e-4,
    "buffer_size": 1_000_000,
    "batch_size": 256,
    "tau": 0.005,
    "ent_coef": "auto",
    "policy_kwargs": {"net_arch": [64, 64]},
}


class SpacesEnv(gym.Env):
    """An env that only carries spaces: lets SB3 build a level's learner without a real env."""

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space) -> None:
        self.observation_space = observation_space
        self.action_space = action_space

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        raise RuntimeError("A hierarchy level's learner is stepped by its hierarchy, not through an env.")


class PrefixedLogger(Logger):
    """Forwards a level learner's records to the hierarchy's logger under a prefix such as ``high/``."""

    def __init__(self, parent: Logger, prefix: str) -> None:
        super().__init__(folder=parent.get_dir(), output_formats=[])
        self.parent = parent
        self.prefix = prefix
        self.level = parent.level

    def record(self, key: str, value: Any, exclude: str | tuple[str, ...] | None = None) -> None:
        self.parent.record(self.prefix + key, value, exclude)

    def record_mean(self, key: str, value: Any, exclude: str | tuple[str, ...] | None = None) -> None:
        self.parent.record_mean(self.prefix + key, value, exclude)

    def dump(self, step: int = 0) -> None:
        # The hierarchy dumps all levels at once.
        pass


def episode_length_from_env(env: VecEnv | None) -> int | None:
    """The time limit T of the (first) env, read from its registration spec."""
    if env is None:
        return None
    for attribute in ("_max_episode_steps", "spec"):
        try:
            value = env.get_attr(attribute, indices=[0])[0]
        except AttributeError:
            continue
        if attribute == "spec":
            value = None if value is None else value.max_episode_steps
        if value is not None:
            return int(value)
    return None


class HierarchicalAlgorithm(EpisodeEngine):
    """
    Base of the hierarchical algorithms: a stack of levels, each an SB3 off-policy learner
    (:class:`~sb3_hits.fast_sac.FastSAC`, SB3's SAC with a leaner update loop, by default) with its own
    :class:`~sb3_hits.buffers.HierarchicalReplayBuffer`. Level 0 acts in the env; level ``i > 0``
    emits (timed) subgoals for level ``i - 1``. Subclasses define the levels' spaces and the rollout.

    :param policy: ``"MultiInputPolicy"`` (each learner's own) or a policy class used at every level
    :param env: the env (goal-based Gymnasium env, env id or VecEnv)
    :param n_levels: number of levels
    :param subgoal_spec: the subgoal space (default: ``env.unwrapped.subgoal_spec``)
    :param level_classes: per level (lowest first), the SB3 off-policy class; ``None`` (or a ``None`` entry): the
        class ``learner`` names
    :param level_kwargs: per level (lowest first), keyword arguments of its learner (``learning_rate``,
        ``buffer_size``, ``batch_size``, ``tau``, ``gamma``, ``ent_coef``, ``target_entropy``, ``policy_kwargs``,
        ...) plus the hierarchy's own ``gradient_steps`` (per env step, may be fractional), ``learning_starts``
        (env steps without training), ``uniform_warmup`` (before ``learning_starts``, act uniformly at random as
        SB3 does (default True) or with the untrained policy, as the original HiTS code), ``n_sampled_goal`` (HER's k),
        ``goal_selection_strategy``, ``hindsight_sampling`` (how batches and their hindsight goals are drawn:
        ``"transition"``, SB3's; ``"pair"``, (transition, future goal) pairs uniform per episode; ``"copies"``, as
        a buffer storing ``min(k, m)`` hindsight copies of each transition, ``m`` its future transitions, so that
        testing penalties weigh less; see :class:`~sb3_hits.buffers.HindsightSampling`; the default is the
        algorithm's per level) and, for timed goals, ``fractional_time_left`` (relabeled times left
        ``n - U(0, 1)``; default False)
    :param learner_kwargs: keyword arguments shared by every level (overridden by ``level_kwargs``)
    :param learner: the learner of the levels whose class is not given: ``"torch"``
        (:class:`~sb3_hits.fast_sac.FastSAC`) or ``"jax"`` (:class:`~sb3_hits.jax_sac.JaxSAC`, needs
        ``pip install "sb3-hits[jax]"``)
    :param train_freq: train every ``train_freq`` env steps (or ``(n, "step")``); ``None`` or ``(1, "episode")``
        trains after every finished episode
    :param max_episode_steps: T, the env's time limit (default: read from the env's registration)
    :param testing_fraction: share of subgoals tested (a missed tested subgoal is penalized; see the subclasses'
        ``deterministic_testing``)
    :param random_action_fraction: share of actions drawn uniformly at every level during training
    :param hindsight_goal_filter: ``(achieved_goals) -> bool`` mask of the env's achieved goals that the top
        level's HER may use as goals (default: ``env.unwrapped.hindsight_goal_filter`` if the env has one, else all)
    :param stats_window_size: episodes and segments averaged in the rollout logs
    :param tensorboard_log: TensorBoard log folder
    :param verbose: verbosity
    :param seed: seed of all random number generators
    :param device: PyTorch device
    :param _init_setup_model: build the levels at construction

    ``model.hierarchy_levels`` holds one :class:`~sb3_hits.levels.Level` per level (its learner, its gradient-step
    schedule, warm-up and optional scripted actions); ``model.levels`` lists their learners.

    Every env step's observations and rewards are checked to be finite (a NaN would turn every parameter NaN);
    ``model.check_finite = False`` skips the check (about 25 µs per env step: a tenth of a step without updates,
    within the noise of a step whose levels train).
    """

    policy_aliases: ClassVar[dict[str, Any]] = {"MultiInputPolicy": "MultiInputPolicy"}
    _level_names: ClassVar[tuple[str, ...]] = ()

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        # Each algorithm's arguments are checked against their annotations (int where int is meant) at the door.
        if "__init__" in vars(cls):
            cls.__init__ = checks.with_checked_arguments(cls.__init__, cls.__name__)  # type: ignore[method-assign]

    def __init__(
        self,
        policy: str | type,
        env: GymEnv | str | None,
        n_levels: int,
        subgoal_spec: SubgoalSpec | None = None,
        level_classes: list[type[OffPolicyAlgorithm] | None] | None = None,
        level_kwargs: list[dict[str, Any] | None] | None = None,
        learner_kwargs: dict[str, Any] | None = None,
        learner: str = "torch",
        train_freq: int | tuple[int, str] | None = None,
        max_episode_steps: int | None = None,
        testing_fraction: float = 0.3,
        random_action_fraction: float = 0.05,
        hindsight_goal_filter: GoalFilterFn | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        super().__init__(
            policy,  # type: ignore[arg-type]
            checks.resolve_env(env),  # the ids of sb3_hits_envs work without importing it
            learning_rate=3e-4,  # each level has its own; see level_kwargs
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            support_multi_env=True,
            seed=seed,
            supported_action_spaces=(spaces.Box,),
        )
        if n_levels < 2:
            raise ValueError(f"A hierarchy needs at least 2 levels, got n_levels={n_levels}.")
        self.n_levels = n_levels
        self.learner = learner
        default_class = learner_class_named(learner)
        classes = list(level_classes) if level_classes is not None else [None] * n_levels
        self.level_classes = [level_class or default_class for level_class in classes]
        self.level_kwargs = [dict(kwargs or {}) for kwargs in (level_kwargs or [None] * n_levels)]
        if len(self.level_classes) != n_levels or len(self.level_kwargs) != n_levels:
            raise ValueError(
                f"level_classes and level_kwargs need one entry per level ({n_levels}), got "
                f"{len(self.level_classes)} and {len(self.level_kwargs)}."
            )
        self.learner_kwargs = dict(learner_kwargs or {})
        self.train_freq = self._check_train_freq(train_freq)
        for name, fraction in (
            ("testing_fraction", testing_fraction),
            ("random_action_fraction", random_action_fraction),
        ):
            if not 0.0 <= fraction <= 1.0:
                raise ValueError(f"{name} must lie in [0, 1], got {fraction}.")
        self.testing_fraction = testing_fraction
        self.random_action_fraction = random_action_fraction
        self.max_episode_steps = max_episode_steps
        self.subgoal_spec = subgoal_spec
        self.hindsight_goal_filter = hindsight_goal_filter
        self.return_objective = False  # the env maximises a return instead of reaching a goal (Ball in cup)
        # `load` constructs without setting up the model, then restores the saved version (if the model has one).
        self.defaults_version = DEFAULTS_VERSION if _init_setup_model else 1
        self._level_states: list[dict[str, Any]] | None = None
        self.hierarchy_levels: list[Level] = []
        self._rollout: Any = None
        self._step_locals: dict[str, Any] = {}
        self._episode_end_wrapped = np.zeros(0, dtype=bool)
        self._interrupting_envs = False
        self._warned_direct_reset = False
        self.check_finite = True
        if self.env is not None:
            check_goal_observation_space(self.observation_space)
            if self.subgoal_spec is None:
                self.subgoal_spec = SubgoalSpec.from_env(self.env)
            if not isinstance(self.subgoal_spec, SubgoalSpec):
                raise TypeError(
                    f"subgoal_spec must be a SubgoalSpec (e.g. SubgoalSpec(space, thresholds, indices=[...])), got "
                    f"{type(self.subgoal_spec).__name__}."
                )
            self.subgoal_spec.check_observation_space(self.observation_space)
            if self.max_episode_steps is None:
                self.max_episode_steps = episode_length_from_env(self.env)
            self._check_compute_reward(self.env)
            self.return_objective = bool(
                self.env.has_attr("return_objective") and self.env.get_attr("return_objective", indices=[0])[0]
            )
            if self.hindsight_goal_filter is None and self.env.has_attr("hindsight_goal_filter"):
                self.hindsight_goal_filter = self.env.get_attr("hindsight_goal_filter", indices=[0])[0]

    # ------------------------------------------------------------------ construction
    @staticmethod
    def _check_compute_reward(env: VecEnv) -> None:
        try:
            has_compute_reward = env.has_attr("compute_reward")
        except AttributeError:
            has_compute_reward = False
        if has_compute_reward and isinstance(env, DummyVecEnv):
            has_compute_reward = callable(getattr(env.envs[0].unwrapped, "compute_reward", None))
        if not has_compute_reward:
            raise ValueError(
                "The environment has no `compute_reward(achieved_goal, desired_goal, info)` method. Hierarchical "
                "agents recompute rewards for hindsight goals; implement it on the env (vectorised over a batch)."
            )

    def _split_level_kwargs(self, level: int) -> tuple[dict[str, Any], dict[str, Any]]:
        """Merge defaults, shared and per-level kwargs; split off what the hierarchy consumes."""
        accepted = inspect.signature(self.level_classes[level].__init__).parameters
        defaults = {**DEFAULT_LEVEL_KWARGS, **self._default_level_kwargs(level)}
        # Defaults only where the level's class (TD3 has no entropy coefficient) or the hierarchy takes them.
        merged = {key: value for key, value in defaults.items() if key in accepted or key in HIERARCHY_LEVEL_KEYS}
        merged.update(self.learner_kwargs)
        merged.update(self.level_kwargs[level])
        # SB3 writes into policy_kwargs: never hand it a dict shared with other levels or the defaults.
        merged = copy.deepcopy(merged)
        for key, reason in ROLLOUT_LOOP_KEYS.items():
            if key in merged:
                raise ValueError(f"`{key}` cannot be set for level {level}: {reason}.")
        hierarchy = {key: merged.pop(key) for key in HIERARCHY_LEVEL_KEYS if key in merged}
        if "gradient_steps" in hierarchy:
            hierarchy["gradient_steps"] = self._check_gradient_steps(hierarchy["gradient_steps"], level)
        return merged, hierarchy

    @staticmethod
    def _check_gradient_steps(gradient_steps: Any, level: int) -> float:
        """A level's gradient steps per env step: 0 or more (fractional allowed), or SB3's -1 (one per env step)."""
        try:
            value = float(gradient_steps)
        except (TypeError, ValueError):
            value = math.nan
        if value == -1:
            return 1.0  # SB3's -1: as many gradient steps as env steps
        if not value >= 0:
            raise ValueError(
                f"gradient_steps of level {level} must be a number of gradient steps per env step (0 or more, may be "
                f"fractional) or -1 (one per env step), got {gradient_steps!r}."
            )
        return value

    @staticmethod
    def _check_train_freq(train_freq: Any) -> int | None:
        """``train_freq`` as env steps, or ``None`` for after every episode; SB3's tuple forms are understood."""
        if isinstance(train_freq, tuple | list) and len(train_freq) == 2:
            frequency, unit = train_freq
            unit = getattr(unit, "value", unit)  # SB3's TrainFreq holds a TrainFrequencyUnit
            if unit == "episode" and frequency == 1:
                return None
            if unit == "step":
                train_freq = frequency
            else:
                raise ValueError(
                    f"train_freq={tuple(train_freq)!r}: a hierarchy trains every n env steps ((n, 'step') or n) or "
                    "after every episode ((1, 'episode') or None)."
                )
        if train_freq is None:
            return None
        if isinstance(train_freq, bool) or not isinstance(train_freq, int | np.integer) or train_freq < 1:
            raise ValueError(
                f"train_freq must be a positive number of env steps, (n, 'step'), None or (1, 'episode') (after "
                f"every episode), got {train_freq!r}."
            )
        return int(train_freq)

    def _default_level_kwargs(self, level: int) -> dict[str, Any]:
        """Per-level defaults of a subclass (e.g. the discount)."""
        return {}

    def _add_level(
        self,
        level: int,
        observation_space: spaces.Dict,
        action_space: spaces.Box,
        negative_critic: bool,
        buffer_kwargs: dict[str, Any],
    ) -> Level:
        """
        Build level ``level`` (the next one, lowest first): its SB3 learner with its hierarchical replay buffer,
        and the hierarchy's settings of it from its kwargs.

        :param level: the level's index
        :param observation_space: the level's observation space
        :param action_space: the level's action space (squashed to [-1, 1] above level 0)
        :param negative_critic: squash its critic to (-∞, 0)
        :param buffer_kwargs: the level's replay buffer arguments beside those its kwargs give
        :return: the level, also in :attr:`hierarchy_levels` and as the attribute ``level_<level>`` (its learner)
        """
        assert level == len(self.hierarchy_levels), "levels are added lowest first"
        learner_class = self.level_classes[level]
        kwargs, hierarchy = self._split_level_kwargs(level)
        buffer_kwargs = {
            "n_sampled_goal": hierarchy.get("n_sampled_goal", 3),
            "goal_selection_strategy": hierarchy.get("goal_selection_strategy", "future"),
            **buffer_kwargs,
        }
        deprecated = deprecated_sampling_flags(
            hierarchy.get("future_pairs"), hierarchy.get("stored_copies"), f"level {level}'s kwargs"
        )
        if deprecated is not None:
            hierarchy["hindsight_sampling"] = deprecated
        if "hindsight_sampling" in hierarchy:
            buffer_kwargs["hindsight_sampling"] = hindsight_sampling_from(hierarchy["hindsight_sampling"])
        if "fractional_time_left" in hierarchy:
            buffer_kwargs["fractional_time_left"] = bool(hierarchy["fractional_time_left"])
        policy_class = resolve_level_policy(learner_class, self.policy_class, negative_critic)
        owner = self._level_owner(level)
        checks.check_learner_arguments({**kwargs, **hierarchy}, owner)

        def build(learner_arguments: dict[str, Any]) -> OffPolicyAlgorithm:
            return learner_class(
                policy_class,
                DummyVecEnv([lambda: SpacesEnv(observation_space, action_space)]),
                learning_starts=0,
                replay_buffer_class=HierarchicalReplayBuffer,
                replay_buffer_kwargs=buffer_kwargs,
                device=self.device,
                verbose=0,
                seed=None,
                **learner_arguments,
            )

        pristine = copy.deepcopy(kwargs)  # SB3 writes into policy_kwargs: the messages show what was given
        try:
            learner = build(kwargs)
        except TypeError as error:
            if "unexpected keyword argument" not in str(error):
                raise self._learner_error(error, level, pristine, build) from error
            raise TypeError(
                f"Invalid keyword argument for level {level} ({learner_class.__name__}): {error}. Check "
                "`learner_kwargs` / `level_kwargs` (hierarchy keys are "
                f"{', '.join(HIERARCHY_LEVEL_KEYS)})."
            ) from error
        except (AssertionError, ValueError) as error:
            raise self._learner_error(error, level, pristine, build) from error
        new_level = Level(
            learner,
            gradient_steps=float(hierarchy.get("gradient_steps", 1.0)),
            learning_starts=int(hierarchy.get("learning_starts", 0)),
            uniform_warmup=bool(hierarchy.get("uniform_warmup", True)),
        )
        self.hierarchy_levels.append(new_level)
        setattr(self, f"level_{level}", learner)  # the learner's saved parameters are named after this attribute
        return new_level

    def _level_owner(self, level: int) -> str:
        """A level as messages name it: ``level 1 (high) of HiTS``."""
        names = self._level_names
        name = f" ({names[level]})" if level < len(names) else ""
        return f"level {level}{name} of {type(self).__name__}"

    def _learner_error(self, error: Exception, level: int, kwargs: dict[str, Any], build: Any) -> Exception:
        """SB3 refused a level's arguments: name the one it refused (of those the user set, not the defaults)."""
        given_keys = {**self.learner_kwargs, **self.level_kwargs[level]}.keys()
        defaults = {key: value for key, value in kwargs.items() if key not in given_keys}
        given = {key: value for key, value in kwargs.items() if key in given_keys}
        return checks.learner_argument_error(
            error, self._level_owner(level), given, lambda arguments: build({**defaults, **arguments})
        )

    @property
    def levels(self) -> list[OffPolicyAlgorithm]:
        """The levels' learners, lowest first (their :class:`~sb3_hits.levels.Level`: :attr:`hierarchy_levels`)."""
        return [level.learner for level in self.hierarchy_levels]

    @property
    def replay_buffer(self) -> list[HierarchicalReplayBuffer] | None:
        """
        The levels' replay buffers, lowest first (``None`` before the levels are built). SB3's callbacks look for
        this attribute: ``CheckpointCallback(save_replay_buffer=True)`` then saves them all with
        :meth:`save_replay_buffer`.
        """
        if len(self.hierarchy_levels) < self.n_levels:
            return None
        return [level.replay_buffer for level in self.hierarchy_levels]

    def _restore_level_states(self) -> None:
        if self._level_states is None:
            return
        for level, state in zip(self.hierarchy_levels, self._level_states):
            level.restore_state(state)

    def _collect_level_states(self) -> None:
        self._level_states = [level.saved_state() for level in self.hierarchy_levels]

    # ------------------------------------------------------------------ saving
    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            *(f"level_{level}" for level in range(self.n_levels)),
            "hierarchy_levels",
            "_rollout",
            "_step_locals",
            "_episode_end_wrapped",
            "_interrupting_envs",
            "_warned_direct_reset",
            "_env_compute_reward",
        ]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts: list[str] = []
        variables: list[str] = []
        for level, learner in enumerate(self.levels):
            level_state_dicts, level_variables = learner._get_torch_save_params()
            state_dicts += [f"level_{level}.{name}" for name in level_state_dicts]
            variables += [f"level_{level}.{name}" for name in level_variables]
        return state_dicts, variables

    def save(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        exclude: Iterable[str] | None = None,
        include: Iterable[str] | None = None,
    ) -> None:
        """Save every level (networks, optimizers, entropy coefficients) and the hierarchy's settings in one zip."""
        self._collect_level_states()
        super().save(path, exclude=exclude, include=include)

    def save_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase) -> None:
        """
        Save the replay buffers of every level in one pickle file.

        :param path: file path (``.pkl`` is appended if missing)
        """
        save_to_pkl(path, {f"level_{level}": learner.replay_buffer for level, learner in enumerate(self.levels)})

    def load_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase, truncate_last_traj: bool = True) -> None:
        """
        Load the replay buffers of every level saved by :meth:`save_replay_buffer`.

        :param path: file path
        :param truncate_last_traj: kept for SB3's signature; buffers only ever hold complete episodes
        """
        buffers = load_from_pkl(path, self.verbose)
        checks.check_loaded_buffers(buffers, self, path)
        for index, level in enumerate(self.hierarchy_levels):
            buffer = buffers[f"level_{index}"]
            assert isinstance(buffer, HierarchicalReplayBuffer)
            buffer.device = self.device
            level.learner.replay_buffer = buffer
        self._attach_buffer_functions()

    def _attach_buffer_functions(self) -> None:
        """(Re)attach the reward functions that buffers need for hindsight goals."""
        top_buffer = self.hierarchy_levels[-1].replay_buffer
        top_buffer.hindsight_goal_filter = self.hindsight_goal_filter
        top_buffer.check_sampling_options()

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfHierarchical],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | str | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfHierarchical:
        """
        Load a model saved by :meth:`save` (SB3's ``load``), after checking that the file holds a whole model of
        this algorithm; ``env`` may be a registered env id.

        :param path: the zip file
        :param env: the env to go on with (an env, a VecEnv or an env id), or ``None`` to only predict
        :param device: PyTorch device
        :param custom_objects: objects to use instead of the saved ones (SB3's)
        :param print_system_info: print the saving and the current system's info
        :param force_reset: reset the env before training
        :param kwargs: attributes to change on the loaded model
        """
        checks.check_saved_hierarchy(path, checks.algorithm_of(cls), kwargs)
        return super().load(  # type: ignore[return-value]
            path,
            env=checks.resolve_env(env),
            device=device,
            custom_objects=custom_objects,
            print_system_info=print_system_info,
            force_reset=force_reset,
            **kwargs,
        )

    # ------------------------------------------------------------------ env
    @staticmethod
    def _wrap_env(env: GymEnv, verbose: int = 0, monitor_wrapper: bool = True) -> VecEnv:
        # SB3 builds every env it is given through here (construction, set_env, load): add the episode-end wrapper.
        return BaseAlgorithm._wrap_env(with_episode_end(env), verbose, monitor_wrapper)

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        super().set_env(env, force_reset=force_reset)
        assert self.env is not None
        self._check_compute_reward(self.env)
        self._rollout = None
        self._resolve_compute_reward()

    def _resolve_compute_reward(self) -> None:
        """Find the env's ``compute_reward``: called in-process for a DummyVecEnv, through ``env_method`` else."""
        env = self.env
        self._env_compute_reward = None
        if isinstance(env, DummyVecEnv):
            self._env_compute_reward = env.envs[0].unwrapped.compute_reward  # type: ignore[attr-defined]
        if env is not None:
            assert isinstance(self.observation_space, spaces.Dict)
            checks.probe_compute_reward(self.compute_env_reward, self.observation_space)

    def compute_env_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        """The env's vectorised ``compute_reward`` on a batch of goals."""
        compute_reward = getattr(self, "_env_compute_reward", None)
        if compute_reward is not None:
            rewards = np.asarray(compute_reward(achieved_goal, desired_goal, None), dtype=np.float32)
        elif self.env is None:
            raise RuntimeError("Rewards of hindsight goals need the env: call `set_env(env)` first.")
        else:
            rewards = self.env.env_method("compute_reward", achieved_goal, desired_goal, None, indices=[0])[0]
        return checks.check_batch_rewards(rewards, len(achieved_goal), getattr(self, "check_finite", True))

    # ------------------------------------------------------------------ acting
    @staticmethod
    def _select(observation: dict[str, np.ndarray], indices: np.ndarray) -> dict[str, np.ndarray]:
        return {key: value[indices] for key, value in observation.items()}

    def _level_actions(
        self,
        level: int,
        observation: dict[str, np.ndarray],
        deterministic: np.ndarray | bool,
        explore: bool,
    ) -> np.ndarray:
        """
        Actions of one level in its squashed range [-1, 1] for a batch of observations.

        :param level: the level
        :param observation: the level's batched Dict observation
        :param deterministic: per entry (or for all), whether to take the mean action
        :param explore: training: uniform actions before ``learning_starts`` (unless the level's ``uniform_warmup``
            is off) and for the random-action share
        :return: scaled actions (a level's ``scripted_actions``, if it has them, as they are)
        """
        settings = self.hierarchy_levels[level]
        learner = settings.learner
        n_actions = len(next(iter(observation.values())))
        action_dim = get_action_dim(learner.action_space)
        deterministic_mask = np.broadcast_to(np.asarray(deterministic, dtype=bool), (n_actions,))
        if settings.scripted_actions is not None:
            scripted = settings.scripted_actions(observation, deterministic_mask)
            return np.asarray(scripted, dtype=np.float32).reshape(n_actions, action_dim)
        if explore and settings.warming_up(self.num_timesteps) and settings.uniform_warmup:
            return self._rng.uniform(-1.0, 1.0, size=(n_actions, action_dim)).astype(np.float32)
        act_numpy = getattr(learner, "act_numpy", None)
        if act_numpy is not None:  # a learner that does not compute with torch (the JAX learner): NumPy in and out
            actions = np.array(act_numpy(observation, deterministic_mask), dtype=np.float32).reshape(n_actions, -1)
        else:
            actions = self._torch_level_actions(learner, observation, deterministic_mask, action_dim)
        if explore:
            stochastic_rows = ~deterministic_mask
            if learner.action_noise is not None and stochastic_rows.any():
                actions[stochastic_rows] = np.clip(actions[stochastic_rows] + learner.action_noise(), -1.0, 1.0)
            random_rows = stochastic_rows & (self._rng.uniform(size=n_actions) < self.random_action_fraction)
            if random_rows.any():
                actions[random_rows] = self._rng.uniform(-1.0, 1.0, size=(int(random_rows.sum()), action_dim))
        return actions

    def _torch_level_actions(
        self,
        learner: OffPolicyAlgorithm,
        observation: dict[str, np.ndarray],
        deterministic_mask: np.ndarray,
        action_dim: int,
    ) -> np.ndarray:
        """A torch learner's actions: FastSAC's ``act`` or the policy's ``_predict``, once per mode present."""
        n_actions = len(deterministic_mask)
        actions = np.empty((n_actions, action_dim), dtype=np.float32)
        with th.no_grad():
            tensor_obs = obs_to_tensor(observation, self.device)
            for mode in (False, True):
                rows = np.flatnonzero(deterministic_mask == mode)
                if len(rows) == 0:
                    continue
                rows_obs = tensor_obs if len(rows) == n_actions else {k: v[rows] for k, v in tensor_obs.items()}
                if isinstance(learner, FastSAC):
                    level_actions = learner.act(rows_obs, deterministic=mode)
                else:
                    level_actions = learner.policy._predict(rows_obs, deterministic=mode)
                actions[rows] = level_actions.cpu().numpy().reshape(len(rows), -1)
        return actions

    def _batch_observation(self, observation: Any) -> tuple[dict[str, np.ndarray], bool]:
        """
        ``predict``'s input as a batch: the env's Dict observation of one env or of a VecEnv.

        :return: the batched observation (float32) and whether the input was already a batch
        """
        if not isinstance(observation, dict):
            raise ValueError(
                f"{type(self).__name__} expects the env's Dict observation (observation, achieved_goal, desired_goal)."
            )
        vectorized = is_vectorized_observation(observation, self.observation_space)  # type: ignore[arg-type]
        batch = {key: np.asarray(value, dtype=np.float32) for key, value in observation.items()}
        if not vectorized:
            batch = {key: value[None] for key, value in batch.items()}
        return batch, vectorized

    def _env_actions(self, scaled_actions: np.ndarray) -> np.ndarray:
        """Map level 0's squashed actions onto the env's action space."""
        return self.hierarchy_levels[0].learner.policy.unscale_action(scaled_actions)

    # ------------------------------------------------------------------ training
    def _setup_model(self) -> None:
        if self.subgoal_spec is None:
            raise ValueError("No subgoal spec: pass `subgoal_spec=` or an env with `subgoal_spec`.")
        self.set_random_seed(self.seed)
        self._rng = np.random.default_rng(self.seed)
        self.hierarchy_levels = []
        self._build_levels()
        self._restore_level_states()
        self._attach_buffer_functions()
        self._resolve_compute_reward()

    def _build_levels(self) -> None:
        raise NotImplementedError

    def _train_levels(self, env_steps: int) -> None:
        """Every level earns and takes its gradient steps for ``env_steps`` more env steps (:meth:`Level.train`)."""
        for level in self.hierarchy_levels:
            level.train(env_steps, self.num_timesteps, self._current_progress_remaining)

    def _set_level_loggers(self) -> None:
        for level, learner in enumerate(self.levels):
            learner.set_logger(PrefixedLogger(self.logger, f"{self._level_names[level]}/"))

    def learn(
        self: SelfHierarchical,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "run",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfHierarchical:
        """
        Train the hierarchy.

        :param total_timesteps: env steps to train for
        :param callback: callback(s) called after every env step (of all envs)
        :param log_interval: dump the logs every ``log_interval`` finished episodes
        :param tb_log_name: TensorBoard run name
        :param reset_num_timesteps: start counting steps (and episodes) from zero
        :param progress_bar: show a progress bar (tqdm / rich)
        :return: the trained model
        """
        total_timesteps, callback = self._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        if reset_num_timesteps or self._rollout is None:
            self._rollout = self._new_rollout()
        self._set_level_loggers()
        callback.on_training_start(locals(), globals())
        assert self.env is not None
        steps_since_training = 0
        episodes_at_last_dump = self._episode_num
        callback.on_rollout_start()
        while self.num_timesteps < total_timesteps:
            episodes_ended = self._rollout_step()
            self.num_timesteps += self.env.num_envs
            steps_since_training += self.env.num_envs
            self._update_current_progress_remaining(self.num_timesteps, total_timesteps)
            callback.update_locals({**locals(), **self._step_locals})
            if not callback.on_step():
                break
            train_now = steps_since_training >= self.train_freq if self.train_freq is not None else episodes_ended > 0
            if train_now:
                callback.on_rollout_end()
                self._train_levels(steps_since_training)
                steps_since_training = 0
                callback.on_rollout_start()
            if log_interval and self._episode_num - episodes_at_last_dump >= log_interval:
                episodes_at_last_dump = self._episode_num
                self._dump_logs()
        callback.on_rollout_end()
        callback.on_training_end()
        return self
