"""Replay buffer of one level of a hierarchy: HER for goals and for timed goals."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from enum import Enum
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.type_aliases import DictReplayBufferSamples
from stable_baselines3.common.vec_env import VecEnv, VecNormalize
from stable_baselines3.her.goal_selection_strategy import KEY_TO_GOAL_STRATEGY, GoalSelectionStrategy
from stable_baselines3.her.her_replay_buffer import HerReplayBuffer

from sb3_hits.timed_goals import TIME_LEFT_KEY, normalized_time_left, timed_goal_reward

# (next_achieved_goal, desired_goal, actions, segment_steps) -> (rewards, terminals)
GoalRewardFn = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
# (achieved_subgoal, subgoal) -> achieved?
SubgoalAchievedFn = Callable[[np.ndarray, np.ndarray], np.ndarray]
# (achieved_goals) -> may they serve as hindsight goals?
GoalFilterFn = Callable[[np.ndarray], np.ndarray]

# Draws per batch entry when looking for a future transition whose achieved goal passes the goal filter.
_FILTERED_GOAL_DRAWS = 8
# Mask cells per chunk when drawing exactly among the accepted goals of episodes.
_ACCEPTED_GOAL_CELLS = 1 << 20


class HindsightSampling(Enum):
    """
    How a buffer draws the (transition, hindsight goal) entries of its batches, in the style of SB3's
    :class:`~stable_baselines3.her.goal_selection_strategy.GoalSelectionStrategy`.

    - ``TRANSITION`` (SB3's HER): a transition uniformly, then, with probability ``k / (k + 1)``, one of its
      future goals.
    - ``PAIR``: (transition, future goal) pairs uniformly among all pairs of an episode, as a buffer storing about
      ``2k(n - i)/n`` relabeled copies of the ``i``-th of ``n`` transitions would.
    - ``COPIES``: entries uniformly from a buffer that would store ``min(k, m)`` relabeled copies beside each
      transition (``m``: the transitions it may take a goal from): transitions without hindsight (testing
      penalties) weigh 1 instead of ``1 + min(k, m)``, so they make up a smaller share of the batches.
    """

    TRANSITION = "transition"
    PAIR = "pair"
    COPIES = "copies"


def hindsight_sampling_from(value: HindsightSampling | str) -> HindsightSampling:
    """
    A :class:`HindsightSampling` from itself or its name, with a clear error.

    :param value: ``"transition"``, ``"pair"``, ``"copies"`` or the enum member
    """
    if isinstance(value, HindsightSampling):
        return value
    try:
        return HindsightSampling(str(value).lower())
    except ValueError:
        choices = ", ".join(repr(member.value) for member in HindsightSampling)
        raise ValueError(f"hindsight_sampling={value!r} is not one of {choices}.") from None


def deprecated_sampling_flags(
    future_pairs: bool | None, stored_copies: bool | None, where: str
) -> HindsightSampling | None:
    """
    The :class:`HindsightSampling` that the boolean options of earlier versions (``future_pairs``,
    ``stored_copies``) asked for, with a deprecation warning; ``None`` if neither was given.

    :param future_pairs: the old ``future_pairs`` flag (``None``: not given)
    :param stored_copies: the old ``stored_copies`` flag (``None``: not given)
    :param where: where they were given, for the messages
    """
    if future_pairs is None and stored_copies is None:
        return None
    warnings.warn(
        f"`future_pairs` and `stored_copies` ({where}) are deprecated: use hindsight_sampling='pair' or 'copies' "
        "(or 'transition', SB3's draw).",
        DeprecationWarning,
        stacklevel=3,
    )
    if future_pairs and stored_copies:
        raise ValueError("`stored_copies` and `future_pairs` are two ways of drawing hindsight goals; set one.")
    if stored_copies:
        return HindsightSampling.COPIES
    if future_pairs:
        return HindsightSampling.PAIR
    return HindsightSampling.TRANSITION


# A level's options of how its buffer draws batches and hindsight goals.
SAMPLING_OPTIONS = ("hindsight_sampling", "fractional_time_left")
# Their names in earlier versions, still accepted (with a deprecation warning).
DEPRECATED_SAMPLING_OPTIONS = ("future_pairs", "stored_copies")


def _env_goal_filter(env: VecEnv | None) -> GoalFilterFn | None:
    """The ``hindsight_goal_filter`` that a VecEnv's envs declare, if any."""
    if env is None:
        return None
    try:
        if env.has_attr("hindsight_goal_filter"):
            return env.get_attr("hindsight_goal_filter", indices=[0])[0]
    except AttributeError:
        pass
    return None


def stack_observations(observations: Sequence[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Per-transition Dict observations stacked into one array per key."""
    return {key: np.stack([observation[key] for observation in observations]) for key in observations[0]}


class SampledArrays(NamedTuple):
    """A sample as NumPy arrays: the fields of SB3's ``DictReplayBufferSamples``, dones and rewards ``(batch, 1)``."""

    observations: dict[str, np.ndarray]
    actions: np.ndarray
    next_observations: dict[str, np.ndarray]
    dones: np.ndarray
    rewards: np.ndarray


def rows_at(array: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """
    ``array[positions, 0]`` of a buffer array of shape ``(buffer_size, 1, ...)``, as a new array.

    ``np.take`` on the env axis's view gathers the same rows several times faster than fancy indexing does on
    buffers of millions of rows (``benchmarks/level_speed.py``).

    :param array: the buffer array
    :param positions: buffer positions, of any shape
    :return: shape ``positions.shape + array.shape[2:]``
    """
    return np.take(array[:, 0], positions, axis=0)


class HierarchicalReplayBuffer(HerReplayBuffer):
    """
    Replay buffer of one level of a hierarchy, with hindsight goals computed in-process.

    Differences to SB3's :class:`~stable_baselines3.HerReplayBuffer`:

    - Transitions are stored one complete episode at a time (:meth:`add_episode`; :meth:`add` caches until the
      episode ends), so the episodes of several environments never interleave and the indices that can be
      sampled are known without scanning the buffer.
    - Relabeled rewards *and dones* come from ``goal_reward_fn`` (SB3 copies the stored done); no round trip to
      the environment.
    - ``timed_goals=True`` (lower level of HiTS): an episode is one timed-subgoal segment, and a hindsight goal
      ``n`` steps ahead relabels both the subgoal (the achieved subgoal ``n`` steps later) and the time left
      (``n``), so the relabeled transition is terminal and rewarded exactly when ``n == 1``.
    - ``future_offset=1`` takes hindsight goals only from strictly later transitions of the episode.
    - ``hindsight_sampling="pair"`` draws the relabeled (transition, hindsight goal) pairs uniformly among all
      such pairs of an episode, as a buffer that stores about ``2k(n - i)/n`` hindsight copies of the ``i``-th of
      ``n`` transitions does; SB3 (``"transition"``) draws the transition uniformly and then one of its future
      goals, which favours goals close to the episode's end.
    - ``fractional_time_left=True`` (timed goals): a goal ``n`` steps ahead gets a time left of ``n - U(0, 1)``
      instead of exactly ``n``, the values a real-valued Δt gives in the rollouts.
    - ``hindsight_sampling="copies"`` samples as a buffer that stores, beside each transition, ``min(k, m)``
      hindsight copies (``m``: the future transitions it may take a goal from) and samples its entries uniformly:
      a transition is drawn with weight ``1 + min(k, m)`` and relabeled
      with probability ``min(k, m) / (1 + min(k, m))``. Transitions without hindsight (testing penalties) weigh 1,
      so they make up a smaller share of the batches than under SB3's uniform draw (for an episode of 10 timed
      subgoals with 3 penalties, ``k = 3`` and ``future_offset=1``: 3/37 instead of 3/13). A buffer whose
      ``her_ratio`` is 0 (no hindsight goals) holds no copies.
    - Transitions added with ``hindsight=False`` (testing penalties) are only ever replayed as they are.
    - ``hindsight_goal_filter`` restricts hindsight goals to achieved goals it accepts (Tennis2D: the ball's
      second bounce).
    - As a flat agent's buffer (SAC+HER: ``SAC(..., replay_buffer_class=HierarchicalReplayBuffer)``), without a
      ``goal_reward_fn``, relabeled rewards come from the env's ``compute_reward`` (0 marks success, which
      terminates) and the goal filter from the env's ``hindsight_goal_filter`` if it has one.

    :param buffer_size: max number of transitions
    :param observation_space: the level's Dict observation space
    :param action_space: the level's action space
    :param env: the VecEnv of a flat agent (SB3 passes it to HER buffers): its ``compute_reward`` rewards hindsight
        goals when no ``goal_reward_fn`` is given, and its ``hindsight_goal_filter`` (if any) is used
    :param device: PyTorch device
    :param n_envs: number of environments that call :meth:`add` (transitions are stored sequentially)
    :param optimize_memory_usage: not supported (as in SB3's HER buffer)
    :param handle_timeout_termination: bootstrap through transitions marked ``TimeLimit.truncated``
    :param n_sampled_goal: hindsight transitions per real transition (HER's k)
    :param goal_selection_strategy: ``"future"`` or ``"final"`` (``"episode"`` only without timed goals)
    :param copy_info_dict: not supported (rewards are computed from goals and stored values)
    :param timed_goals: relabel time together with the goal (lower level of HiTS)
    :param delta_t_max: Δt_max, to normalize the relabeled time (required with ``timed_goals``)
    :param future_offset: 0 to include the transition's own next achieved goal (SB3), 1 for strictly later ones
    :param hindsight_sampling: how batches and their hindsight goals are drawn: ``"transition"`` (SB3's),
        ``"pair"`` or ``"copies"`` (both ``"future"`` strategy only); see :class:`HindsightSampling`
    :param fractional_time_left: relabeled times left ``n - U(0, 1)`` instead of ``n`` (timed goals only)
    :param goal_reward_fn: ``(next_achieved_goal, desired_goal, actions, segment_steps) -> (rewards, terminals)``
        for relabeled goals (required without ``timed_goals``)
    :param subgoal_achieved_fn: ``(achieved_subgoal, subgoal) -> bool`` (required with ``timed_goals``)
    :param hindsight_goal_filter: ``(achieved_goals) -> bool`` mask of achieved goals usable as hindsight goals
        (default: all)
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Dict,
        action_space: spaces.Space,
        env: VecEnv | None = None,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        n_sampled_goal: int = 4,
        goal_selection_strategy: GoalSelectionStrategy | str = "future",
        copy_info_dict: bool = False,
        timed_goals: bool = False,
        delta_t_max: float | None = None,
        future_offset: int = 0,
        hindsight_sampling: HindsightSampling | str = HindsightSampling.TRANSITION,
        fractional_time_left: bool = False,
        goal_reward_fn: GoalRewardFn | None = None,
        subgoal_achieved_fn: SubgoalAchievedFn | None = None,
        hindsight_goal_filter: GoalFilterFn | None = None,
        future_pairs: bool | None = None,
        stored_copies: bool | None = None,
    ) -> None:
        if optimize_memory_usage or copy_info_dict:
            raise ValueError("HierarchicalReplayBuffer supports neither optimize_memory_usage nor copy_info_dict.")
        # Storage is sequential (one column), whatever the number of envs that feed it; SB3's HER
        # initializer is skipped because its per-slot info dicts cost gigabytes at the paper's buffer sizes.
        DictReplayBuffer.__init__(
            self,
            buffer_size,
            observation_space,
            action_space,
            device=device,
            n_envs=1,
            optimize_memory_usage=False,
            handle_timeout_termination=handle_timeout_termination,
        )
        self.env = env
        self.copy_info_dict = False
        if hindsight_goal_filter is None:
            hindsight_goal_filter = _env_goal_filter(env)
        if isinstance(goal_selection_strategy, str):
            goal_selection_strategy = KEY_TO_GOAL_STRATEGY[goal_selection_strategy.lower()]
        self.goal_selection_strategy = goal_selection_strategy
        if timed_goals:
            if goal_selection_strategy == GoalSelectionStrategy.EPISODE:
                raise ValueError("The 'episode' strategy makes no sense for timed goals; use 'future' or 'final'.")
            if delta_t_max is None or delta_t_max <= 0:
                raise ValueError("Timed-goal relabeling needs a positive `delta_t_max`.")
            if TIME_LEFT_KEY not in observation_space.spaces:
                raise ValueError(f"Timed-goal relabeling needs a '{TIME_LEFT_KEY}' observation key.")
        if future_offset not in (0, 1):
            raise ValueError(f"`future_offset` must be 0 or 1, got {future_offset}.")
        if n_sampled_goal < 0:
            raise ValueError(
                f"n_sampled_goal (HER's k, hindsight goals per transition) must be 0 or more, got {n_sampled_goal}."
            )
        self.n_sampled_goal = n_sampled_goal
        self.her_ratio = 1 - (1.0 / (n_sampled_goal + 1))
        self.timed_goals = timed_goals
        self.delta_t_max = delta_t_max
        self.future_offset = future_offset
        deprecated = deprecated_sampling_flags(future_pairs, stored_copies, "HierarchicalReplayBuffer")
        self.hindsight_sampling = deprecated or hindsight_sampling_from(hindsight_sampling)
        self.fractional_time_left = fractional_time_left
        self.goal_reward_fn = goal_reward_fn
        self.subgoal_achieved_fn = subgoal_achieved_fn
        self.hindsight_goal_filter = hindsight_goal_filter
        self.check_sampling_options()
        self.n_feeding_envs = n_envs
        self.goal_source = np.ones((self.buffer_size, 1), dtype=bool)
        self.hindsight = np.zeros((self.buffer_size, 1), dtype=bool)
        self.segment_steps = np.zeros((self.buffer_size, 1), dtype=np.float32)
        self.ep_start = np.zeros((self.buffer_size, 1), dtype=np.int64)
        self.ep_length = np.zeros((self.buffer_size, 1), dtype=np.int64)
        self._current_ep_start = np.zeros(1, dtype=np.int64)
        # Positions right after `pos` that belong to a partly overwritten (so unsampleable) episode.
        self._n_tail = 0
        # Per transition, the transitions of its episode whose achieved goal it may take as a hindsight goal (later
        # ones, itself with future_offset=0, those the goal filter accepts): bounds its copies under "copies".
        self.goal_candidates = np.zeros((self.buffer_size, 1), dtype=np.int32)
        # Bounds a transition's stored copies, for the rejection draw of "copies".
        self._longest_episode = 0
        self._episode_caches: list[list[tuple[Any, ...]]] = [[] for _ in range(n_envs)]

    def check_sampling_options(self) -> None:
        """
        Refuse combinations of the sampling options that define no draw; called by the constructor, and again by
        a hierarchy once it attaches the env's hindsight goal filter.
        """
        if self.hindsight_sampling != HindsightSampling.TRANSITION:
            option = f"hindsight_sampling={self.hindsight_sampling.value!r}"
            if self.goal_selection_strategy != GoalSelectionStrategy.FUTURE:
                raise ValueError(
                    f"{option} draws future goals: use it with the 'future' strategy (or "
                    "hindsight_sampling='transition')."
                )
            if self.hindsight_goal_filter is not None and self.future_pairs:
                raise ValueError(
                    f"{option} cannot be combined with the env's hindsight goal filter (`hindsight_goal_filter`): "
                    "use hindsight_sampling='transition' or 'copies' for that level."
                )
        if self.fractional_time_left and not self.timed_goals:
            raise ValueError(
                "`fractional_time_left` relabels the time of timed goals, which only HiTS's lower level has: set it "
                "in `low_kwargs` (this buffer has `timed_goals=False`)."
            )

    @property
    def future_pairs(self) -> bool:
        """Whether batches draw (transition, future goal) pairs uniformly per episode (``"pair"``)."""
        return self.hindsight_sampling == HindsightSampling.PAIR

    @property
    def stored_copies(self) -> bool:
        """Whether batches are drawn as from a buffer storing hindsight copies (``"copies"``)."""
        return self.hindsight_sampling == HindsightSampling.COPIES

    def __getstate__(self) -> dict[str, Any]:
        state = super().__getstate__()
        # Reward functions are bound to the algorithm; it attaches them again after loading.
        state["goal_reward_fn"] = None
        state["subgoal_achieved_fn"] = None
        state["hindsight_goal_filter"] = None
        if not self.full:
            _store_written_rows(state, self.buffer_size, self.pos)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        _restore_unwritten_rows(state)
        # Buffers pickled before these options existed sampled with them off: a resumed run keeps doing so.
        if "hindsight_sampling" not in state:
            pairs, copies = state.pop("future_pairs", False), state.pop("stored_copies", False)
            state["hindsight_sampling"] = (
                HindsightSampling.COPIES
                if copies
                else (HindsightSampling.PAIR if pairs else HindsightSampling.TRANSITION)
            )
        state.setdefault("fractional_time_left", False)
        if "_longest_episode" not in state:
            state["_longest_episode"] = int(state["ep_length"].max(initial=0))
        if "goal_candidates" not in state:
            # Buffers pickled before the count never combined "copies" with a goal filter: later transitions count.
            index = (np.arange(len(state["ep_start"]))[:, None] - state["ep_start"]) % len(state["ep_start"])
            offset = state.get("future_offset", 0)
            state["goal_candidates"] = np.maximum(state["ep_length"] - index - offset, 0).astype(np.int32)
        super().__setstate__(state)

    @property
    def n_sampleable(self) -> int:
        """Number of transitions that :meth:`sample` can return."""
        return self.buffer_size - self._n_tail if self.full else self.pos

    def add(  # type: ignore[override]
        self,
        obs: dict[str, np.ndarray],
        next_obs: dict[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """
        SB3's per-step interface: transitions of each env are cached and stored when its episode ends.

        ``infos[i]`` may hold ``TimeLimit.truncated`` (bootstrap), ``hindsight`` (default True) and
        ``segment_steps`` (default 1).
        """
        for env_index in range(self.n_feeding_envs):
            info = infos[env_index]
            self._episode_caches[env_index].append(
                (
                    {key: np.array(value[env_index]) for key, value in obs.items()},
                    {key: np.array(value[env_index]) for key, value in next_obs.items()},
                    np.array(action[env_index]),
                    float(reward[env_index]),
                    bool(done[env_index]),
                    bool(info.get("TimeLimit.truncated", False)),
                    bool(info.get("hindsight", True)),
                    float(info.get("segment_steps", 1.0)),
                )
            )
            if done[env_index]:
                self._flush_cache(env_index)

    def _flush_cache(self, env_index: int) -> None:
        cache = self._episode_caches[env_index]
        if not cache:
            return
        columns = list(zip(*cache))
        self.add_episode(
            observations=stack_observations(columns[0]),
            next_observations=stack_observations(columns[1]),
            actions=np.stack(columns[2]),
            rewards=np.asarray(columns[3]),
            dones=np.asarray(columns[4]),
            timeouts=np.asarray(columns[5]),
            hindsight=np.asarray(columns[6]),
            segment_steps=np.asarray(columns[7]),
        )
        self._episode_caches[env_index] = []

    def add_episode(
        self,
        observations: dict[str, np.ndarray],
        next_observations: dict[str, np.ndarray],
        actions: np.ndarray,
        rewards: np.ndarray,
        dones: np.ndarray,
        timeouts: np.ndarray | None = None,
        hindsight: np.ndarray | None = None,
        segment_steps: np.ndarray | None = None,
    ) -> None:
        """
        Store one complete episode (for the lower level of HiTS: one timed-subgoal segment).

        :param observations: per key, shape ``(length, *key_shape)``
        :param next_observations: per key, shape ``(length, *key_shape)``
        :param actions: shape ``(length, action_dim)``, in the policy's (scaled) action range
        :param rewards: shape ``(length,)``
        :param dones: shape ``(length,)``: terminal for this level (no bootstrap) or the episode's last step
        :param timeouts: shape ``(length,)``: ends that must bootstrap (time limits, cut segments)
        :param hindsight: shape ``(length,)``: whether the transition may get a hindsight goal
        :param segment_steps: shape ``(length,)``: env steps the transition lasted (higher levels)
        """
        length = len(rewards)
        if length == 0:
            return
        if length > self.buffer_size:
            raise ValueError(f"An episode of {length} transitions does not fit a buffer of size {self.buffer_size}.")
        positions = (self.pos + np.arange(length)) % self.buffer_size
        self._invalidate_overwritten_tail(int(positions[-1]), length)
        for key in self.observations:
            self.observations[key][positions, 0] = observations[key].reshape(self.observations[key][positions, 0].shape)
            self.next_observations[key][positions, 0] = next_observations[key].reshape(
                self.next_observations[key][positions, 0].shape
            )
        self.actions[positions, 0] = np.asarray(actions).reshape((length, self.action_dim))
        self.rewards[positions, 0] = rewards
        self.dones[positions, 0] = dones
        self.timeouts[positions, 0] = False if timeouts is None or not self.handle_timeout_termination else timeouts
        self.hindsight[positions, 0] = True if hindsight is None else hindsight
        self.segment_steps[positions, 0] = 1.0 if segment_steps is None else segment_steps
        if self.hindsight_goal_filter is not None:
            self.goal_source[positions, 0] = self.hindsight_goal_filter(next_observations["achieved_goal"])
        self.goal_candidates[positions, 0] = self._count_goal_candidates(self.goal_source[positions, 0])
        self.ep_start[positions, 0] = self.pos
        self.ep_length[positions, 0] = length
        self._longest_episode = max(self._longest_episode, length)
        if self.pos + length >= self.buffer_size:
            self.full = True
        self.pos = (self.pos + length) % self.buffer_size
        self._current_ep_start[0] = self.pos

    def _count_goal_candidates(self, goal_source: np.ndarray) -> np.ndarray:
        """
        Per transition of an episode, how many of its episode's achieved goals it may take as hindsight goals.

        :param goal_source: per transition of the episode, whether its achieved goal passes the goal filter
        :return: counts, shape ``(length,)``
        """
        # Sources at or after each index, then shifted by the offset (strictly later goals with future_offset=1).
        at_or_after = np.cumsum(goal_source[::-1].astype(np.int64))[::-1]
        counts = np.zeros(len(goal_source), dtype=np.int64)
        counts[: len(goal_source) - self.future_offset] = at_or_after[self.future_offset :]
        return counts

    def _invalidate_overwritten_tail(self, last_position: int, length: int) -> None:
        """Mark the rest of an old episode that the write ending at ``last_position`` cut into as unsampleable."""
        old_length = int(self.ep_length[last_position, 0])
        if old_length > 0:
            old_start = int(self.ep_start[last_position, 0])
            offset = (last_position - old_start) % self.buffer_size
            tail = (old_start + np.arange(offset + 1, old_length)) % self.buffer_size
            self.ep_length[tail, 0] = 0
            self._n_tail = len(tail)
        else:
            # The write ends inside the previous tail (or in never-written space).
            self._n_tail = max(self._n_tail - length, 0) if self.full else 0

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> DictReplayBufferSamples:  # type: ignore[override]
        """
        Sample real and hindsight transitions.

        :param batch_size: number of transitions
        :param env: VecNormalize to normalize observations (as in SB3)
        :return: the samples, with hindsight goals, rewards and dones where relabeled
        """
        arrays = self.sample_arrays(batch_size, env)
        return DictReplayBufferSamples(
            observations={key: self.to_torch(value) for key, value in arrays.observations.items()},
            actions=self.to_torch(arrays.actions),
            next_observations={key: self.to_torch(value) for key, value in arrays.next_observations.items()},
            dones=self.to_torch(arrays.dones),
            rewards=self.to_torch(arrays.rewards),
        )

    def sample_arrays(self, batch_size: int, env: VecNormalize | None = None) -> SampledArrays:
        """
        :meth:`sample` as NumPy arrays, for learners that do not compute with torch (no conversion, no copy).

        :param batch_size: number of transitions
        :param env: VecNormalize to normalize observations (as in SB3)
        :return: the samples, with hindsight goals, rewards and dones where relabeled
        """
        batch_indices, future_indices, relabel = self._sample_future_indices(self.draw_positions(batch_size))
        observations = {key: rows_at(value, batch_indices) for key, value in self.observations.items()}
        next_observations = {key: rows_at(value, batch_indices) for key, value in self.next_observations.items()}
        actions = rows_at(self.actions, batch_indices)
        rewards = rows_at(self.rewards, batch_indices)
        dones = rows_at(self.dones, batch_indices) * (1.0 - rows_at(self.timeouts, batch_indices))

        if relabel.any():
            relabeled = np.flatnonzero(relabel)
            self._relabel(
                relabeled,
                batch_indices[relabeled],
                future_indices[relabeled],
                observations,
                next_observations,
                rewards,
                dones,
            )

        observations = self._normalize_obs(observations, env)  # type: ignore[assignment]
        next_observations = self._normalize_obs(next_observations, env)  # type: ignore[assignment]
        return SampledArrays(
            observations=observations,  # type: ignore[arg-type]
            actions=actions,
            next_observations=next_observations,  # type: ignore[arg-type]
            dones=dones.astype(np.float32).reshape(-1, 1),
            rewards=self._normalize_reward(rewards.reshape(-1, 1), env),
        )

    def sample_batches(
        self, n_batches: int, batch_size: int, env: VecNormalize | None = None
    ) -> list[DictReplayBufferSamples]:
        """
        ``n_batches`` independent batches from one call of :meth:`sample` (the same distribution as calling it
        ``n_batches`` times: every entry is drawn independently), so that NumPy's per-call overhead is paid once.

        :param n_batches: number of batches
        :param batch_size: transitions per batch
        :param env: VecNormalize to normalize observations (as in SB3)
        :return: the batches, views of one sample
        """
        samples = self.sample(n_batches * batch_size, env)
        observations = {key: value.split(batch_size) for key, value in samples.observations.items()}
        next_observations = {key: value.split(batch_size) for key, value in samples.next_observations.items()}
        actions, dones, rewards = (
            tensor.split(batch_size) for tensor in (samples.actions, samples.dones, samples.rewards)
        )
        return [
            DictReplayBufferSamples(
                observations={key: value[batch] for key, value in observations.items()},
                actions=actions[batch],
                next_observations={key: value[batch] for key, value in next_observations.items()},
                dones=dones[batch],
                rewards=rewards[batch],
            )
            for batch in range(n_batches)
        ]

    def draw_positions(self, batch_size: int) -> np.ndarray:
        """
        The buffer positions of a batch, before hindsight goals are chosen: uniform over the stored transitions,
        or with ``stored_copies`` weighted by each transition's ``1 + copies``.

        :param batch_size: number of positions
        :return: buffer positions
        """
        n_sampleable = self.n_sampleable
        if n_sampleable == 0:
            raise RuntimeError("Unable to sample before the end of the first episode (or segment) of this level.")
        start = (self.pos + self._n_tail) if self.full else 0
        if not self.stored_copies:
            return (start + np.random.randint(0, n_sampleable, size=batch_size)) % self.buffer_size
        # Rejection draw: uniform positions kept with probability (1 + copies) / bound, the same distribution as
        # a draw over stored entries, without a pass over the buffer.
        bound = 1 + min(self._copies_per_transition(), self._longest_episode)
        drawn = np.empty(batch_size, dtype=np.int64)
        filled = 0
        while filled < batch_size:
            pending = batch_size - filled
            candidates = (start + np.random.randint(0, n_sampleable, size=pending)) % self.buffer_size
            kept = candidates[np.random.uniform(size=pending) * bound < 1 + self.hindsight_copies(candidates)]
            drawn[filled : filled + len(kept)] = kept
            filled += len(kept)
        return drawn

    def _copies_per_transition(self) -> int:
        """HER's k, or 0 where hindsight goals are switched off (``her_ratio`` 0)."""
        return self.n_sampled_goal if self.her_ratio > 0 else 0

    def hindsight_copies(self, positions: np.ndarray) -> np.ndarray:
        """
        Hindsight copies that a buffer storing them would hold of each transition: ``min(k, m)`` with ``m`` the
        transitions of its episode it may take a goal from (its later ones, and itself with ``future_offset=0``),
        0 for transitions without hindsight.

        :param positions: buffer positions of stored transitions
        :return: copies per position
        """
        candidates = rows_at(self.goal_candidates, positions)
        return np.where(rows_at(self.hindsight, positions), np.minimum(self._copies_per_transition(), candidates), 0)

    def _sample_future_indices(self, batch_indices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Choose, for HER's share of the batch, the transition whose achieved goal becomes the new goal.

        :param batch_indices: buffer positions from :meth:`draw_positions`
        :return: the batch's buffer positions (with ``future_pairs``, relabeled entries may move to another
            transition of the same episode), buffer positions of the goal transitions, and which entries get relabeled
        """
        episode_start = rows_at(self.ep_start, batch_indices)
        episode_length = rows_at(self.ep_length, batch_indices)
        index_in_episode = (batch_indices - episode_start) % self.buffer_size
        if self.stored_copies:
            # Of a transition's 1 + c stored entries, c are hindsight copies.
            copies = self.hindsight_copies(batch_indices)
            her_share = np.random.uniform(size=len(batch_indices)) * (1 + copies) >= 1
        else:
            her_share = np.random.uniform(size=len(batch_indices)) < self.her_ratio
        if self.future_pairs:
            transition, chosen, has_candidate = self._draw_future_pairs(index_in_episode, episode_length)
            moved = (episode_start + transition) % self.buffer_size
            # Whether a pair is relabeled depends on its transition only (testing penalties never are), so the
            # pairs of the eligible transitions stay uniform.
            relabel = her_share & has_candidate & rows_at(self.hindsight, moved)
            batch_indices = np.where(relabel, moved, batch_indices)
            return batch_indices, (episode_start + chosen) % self.buffer_size, relabel
        wants_hindsight = her_share & rows_at(self.hindsight, batch_indices)
        if self.goal_selection_strategy == GoalSelectionStrategy.FUTURE:
            first_candidate = index_in_episode + self.future_offset
            has_candidate = first_candidate < episode_length
            # Uniform integer in [first_candidate, episode_length) where that range is not empty.
            span = np.maximum(episode_length - first_candidate, 1)
            chosen = first_candidate + np.floor(np.random.uniform(size=len(batch_indices)) * span).astype(np.int64)
            if self.hindsight_goal_filter is not None and self.stored_copies:
                # A stored copy always holds an accepted goal: draw one of them exactly.
                rows = np.flatnonzero(wants_hindsight & has_candidate)
                chosen[rows], has_candidate[rows] = self._draw_accepted_goal(
                    first_candidate[rows], episode_length[rows], episode_start[rows]
                )
            elif self.hindsight_goal_filter is not None:
                chosen, has_candidate = self._redraw_filtered(
                    chosen, has_candidate, first_candidate, span, episode_start
                )
        elif self.goal_selection_strategy == GoalSelectionStrategy.FINAL:
            chosen = episode_length - 1
            has_candidate = chosen >= index_in_episode + self.future_offset
        else:  # episode
            chosen = np.floor(np.random.uniform(size=len(batch_indices)) * episode_length).astype(np.int64)
            has_candidate = np.ones(len(batch_indices), dtype=bool)
        future_indices = (episode_start + chosen) % self.buffer_size
        return batch_indices, future_indices, wants_hindsight & has_candidate

    def _draw_future_pairs(
        self, index_in_episode: np.ndarray, episode_length: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Pairs (transition ``i``, goal transition ``j``), uniform over ``j >= i + future_offset`` within each episode.

        Given a uniformly drawn transition, a second index of the same episode is drawn and the two are sorted,
        so that every pair ``i < j`` arises from exactly two equally likely draws. With ``future_offset=0`` the
        draw has ``n + 1`` outcomes, the extra one standing for the pair ``(i, i)``, which has only one ordering.

        :param index_in_episode: the drawn transitions' indices within their episodes
        :param episode_length: their episodes' lengths
        :return: indices within the episode of the transition and of the goal, and which pairs exist
        """
        draw = np.random.uniform(size=len(index_in_episode))
        if self.future_offset == 0:
            other = np.floor(draw * (episode_length + 1)).astype(np.int64)
            other = np.where(other == episode_length, index_in_episode, other)
        else:
            # Any other transition of the episode.
            other = np.floor(draw * np.maximum(episode_length - 1, 1)).astype(np.int64)
            other = other + (other >= index_in_episode)
        transition = np.minimum(index_in_episode, other)
        goal = np.maximum(index_in_episode, other)
        has_candidate = (goal < episode_length) & (goal >= transition + self.future_offset)
        return transition, goal, has_candidate

    def _draw_accepted_goal(
        self, first_candidate: np.ndarray, episode_length: np.ndarray, episode_start: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """
        Per entry, an index uniform among the transitions in ``[first_candidate, episode_length)`` whose achieved
        goal the filter accepts.

        :param first_candidate: per entry, the first index in its episode that may serve
        :param episode_length: per entry, its episode's length
        :param episode_start: per entry, its episode's first buffer position
        :return: the chosen indices within the episodes, and which entries have an accepted goal at all
        """
        window = max(self._longest_episode, 1)
        chosen = first_candidate.copy()
        found = np.zeros(len(first_candidate), dtype=bool)
        draws = np.random.uniform(size=len(first_candidate))
        # Rows in chunks, so that the (rows × window) masks stay small for long episodes.
        chunk = max(1, _ACCEPTED_GOAL_CELLS // window)
        for start in range(0, len(first_candidate), chunk):
            rows = slice(start, start + chunk)
            offsets = first_candidate[rows, None] + np.arange(window)[None, :]
            inside = offsets < episode_length[rows, None]
            accepted = rows_at(self.goal_source, (episode_start[rows, None] + offsets) % self.buffer_size) & inside
            n_accepted = accepted.sum(axis=1)
            rank = np.floor(draws[rows] * np.maximum(n_accepted, 1)).astype(np.int64)
            # The (rank + 1)-th accepted index of each row.
            column = np.argmax(np.cumsum(accepted, axis=1, dtype=np.int32) > rank[:, None], axis=1)
            chosen[rows] = first_candidate[rows] + column
            found[rows] = n_accepted > 0
        return chosen, found

    def _redraw_filtered(
        self,
        chosen: np.ndarray,
        has_candidate: np.ndarray,
        first_candidate: np.ndarray,
        span: np.ndarray,
        episode_start: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Redraw future transitions whose achieved goal the filter rejects; give up after a few draws."""
        accepted = rows_at(self.goal_source, (episode_start + chosen) % self.buffer_size) & has_candidate
        for _ in range(_FILTERED_GOAL_DRAWS - 1):
            pending = np.flatnonzero(has_candidate & ~accepted)
            if len(pending) == 0:
                break
            redrawn = first_candidate[pending] + np.floor(np.random.uniform(size=len(pending)) * span[pending])
            chosen[pending] = redrawn.astype(np.int64)
            accepted[pending] = rows_at(self.goal_source, (episode_start[pending] + chosen[pending]) % self.buffer_size)
        return chosen, accepted

    def _relabel(
        self,
        batch_positions: np.ndarray,
        buffer_indices: np.ndarray,
        future_indices: np.ndarray,
        observations: dict[str, np.ndarray],
        next_observations: dict[str, np.ndarray],
        rewards: np.ndarray,
        dones: np.ndarray,
    ) -> None:
        """Overwrite goals (and time), rewards and dones of the relabeled batch entries in place."""
        new_goals = rows_at(self.next_observations["achieved_goal"], future_indices)
        observations["desired_goal"][batch_positions] = new_goals
        next_observations["desired_goal"][batch_positions] = new_goals
        next_achieved = next_observations["achieved_goal"][batch_positions]
        if self.timed_goals:
            assert self.subgoal_achieved_fn is not None and self.delta_t_max is not None
            # The new goal is due n steps after the transition's observation: n = 1 means at its next observation.
            steps_ahead = ((future_indices - buffer_indices) % self.buffer_size + 1).astype(np.float64)
            # A real-valued Δt leaves a time in (n - 1, n] at the observation n steps before it is due.
            time_left = (
                steps_ahead - np.random.uniform(size=len(steps_ahead)) if self.fractional_time_left else steps_ahead
            )
            time_feature = normalized_time_left(time_left, self.delta_t_max)[:, None]
            next_time_feature = normalized_time_left(time_left - 1.0, self.delta_t_max)[:, None]
            observations[TIME_LEFT_KEY][batch_positions] = time_feature
            next_observations[TIME_LEFT_KEY][batch_positions] = next_time_feature
            new_rewards, due_now = timed_goal_reward(
                self.subgoal_achieved_fn, next_achieved, new_goals, time_left - 1.0
            )
            rewards[batch_positions] = new_rewards
            dones[batch_positions] = due_now.astype(np.float32)
        else:
            goal_reward_fn = self.goal_reward_fn or self._env_goal_reward
            new_rewards, terminals = goal_reward_fn(
                next_achieved,
                new_goals,
                rows_at(self.actions, buffer_indices),
                rows_at(self.segment_steps, buffer_indices),
            )
            rewards[batch_positions] = new_rewards
            dones[batch_positions] = np.asarray(terminals, dtype=np.float32)

    def _env_goal_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, actions: np.ndarray, segment_steps: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """A flat agent's hindsight rewards: the env's ``compute_reward``, terminal where it gives 0 (success)."""
        if self.env is None:
            raise RuntimeError(
                "HierarchicalReplayBuffer needs `goal_reward_fn` or the env (a flat agent's buffer gets it from SB3) "
                "to reward hindsight goals."
            )
        rewards = np.asarray(
            self.env.env_method("compute_reward", achieved_goal, desired_goal, None, indices=[0])[0], dtype=np.float32
        ).reshape(-1)
        return rewards, np.isclose(rewards, 0.0)

    def set_env(self, env: VecEnv) -> None:
        """
        Give a loaded flat agent's buffer its env again (SB3 calls this in ``load_replay_buffer``).

        :param env: the VecEnv
        """
        self.env = env
        if self.hindsight_goal_filter is None:
            self.hindsight_goal_filter = _env_goal_filter(env)

    def truncate_last_trajectory(self) -> None:
        """Store the transitions cached for unfinished episodes as truncated episodes (bootstrapped)."""
        for env_index, cache in enumerate(self._episode_caches):
            if cache:
                last = cache[-1]
                cache[-1] = (*last[:4], True, True, *last[6:])
                self._flush_cache(env_index)


# Pickled buffers that are not full keep only their written rows, under these keys.
_STORED_ROWS_KEY = "_stored_rows"
_UNWRITTEN_ROW_KEY = "_unwritten_row"


def _store_written_rows(state: dict[str, Any], buffer_size: int, pos: int) -> None:
    """
    Cut every per-row array of a buffer's pickled state (observation dicts included) to its ``pos`` written rows,
    keeping one unwritten row of each to refill the rest: a run checkpointed early in a 2e7-transition buffer then
    writes what it stored, not the whole allocation.

    :param state: the state :meth:`HierarchicalReplayBuffer.__getstate__` returns, changed in place
    :param buffer_size: rows per array
    :param pos: rows written so far (the buffer is not full)
    """
    unwritten_rows: dict[str, Any] = {}
    for key, value in state.items():
        if _is_per_row(value, buffer_size):
            state[key], unwritten_rows[key] = value[:pos], value[pos].copy()
        elif isinstance(value, dict) and value and all(_is_per_row(array, buffer_size) for array in value.values()):
            state[key] = {name: array[:pos] for name, array in value.items()}
            unwritten_rows[key] = {name: array[pos].copy() for name, array in value.items()}
    state[_STORED_ROWS_KEY] = pos
    state[_UNWRITTEN_ROW_KEY] = unwritten_rows


def _is_per_row(value: Any, buffer_size: int) -> bool:
    """Whether ``value`` is an array with one row per buffer position."""
    return isinstance(value, np.ndarray) and value.ndim > 0 and len(value) == buffer_size


def _restore_unwritten_rows(state: dict[str, Any]) -> None:
    """
    Undo :func:`_store_written_rows`: every cut array gets its ``buffer_size`` rows back, the unwritten ones equal
    to the kept unwritten row (zero rows stay untouched pages, as in a new buffer).

    :param state: a pickled buffer's state, changed in place (states without cut arrays are left as they are)
    """
    if _STORED_ROWS_KEY not in state:
        return
    state.pop(_STORED_ROWS_KEY)
    buffer_size = state["buffer_size"]
    for key, unwritten in state.pop(_UNWRITTEN_ROW_KEY).items():
        if key not in state:
            continue
        if isinstance(unwritten, dict):
            state[key] = {name: _refilled(state[key][name], row, buffer_size) for name, row in unwritten.items()}
        else:
            state[key] = _refilled(state[key], unwritten, buffer_size)


def _refilled(written: np.ndarray, unwritten_row: np.ndarray, buffer_size: int) -> np.ndarray:
    """``written`` followed by copies of ``unwritten_row`` up to ``buffer_size`` rows."""
    array = np.zeros((buffer_size, *written.shape[1:]), dtype=written.dtype)
    array[: len(written)] = written
    if np.any(unwritten_row):
        array[len(written) :] = unwritten_row
    return array
