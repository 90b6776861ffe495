"""
What the environments share, on NumPy and Gymnasium alone (no torch, no Stable-Baselines3), so that importing an env
is light: the subgoal specification (which part of the state a higher level may ask a lower level to control), the
check of a goal-based observation space, and the hook through which algorithms show their subgoal.

``sb3_hits.subgoals`` re-exports :class:`SubgoalSpec` (``from sb3_hits import SubgoalSpec``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

__all__ = ["AchievedSubgoalFn", "SubgoalRenderMixin", "SubgoalSpec", "check_goal_observation_space"]

AchievedSubgoalFn = Callable[[np.ndarray], np.ndarray]


class SubgoalSpec:
    """
    The subgoal space G⁰ of a hierarchy, the map f_G from an observation to the achieved subgoal,
    and the achievement criterion.

    A subgoal is achieved when, for every group k of subgoal dimensions,
    ``‖f_G(s)[group_k] - g[group_k]‖₂ < thresholds[k]``.

    :param space: Box of the subgoal space. Its bounds map the higher level's squashed actions to subgoals.
    :param thresholds: one achievement threshold per group of dimensions (or a scalar for all groups).
    :param groups: the groups of subgoal dimensions compared with the L2 norm, e.g. ``[[0, 1], [2, 3]]`` for
        (position, velocity) in 2-D. Default: one group per dimension.
    :param indices: indices into ``observation["observation"]`` whose values form the achieved subgoal.
    :param achieved_subgoal_fn: alternative to ``indices``: a function mapping a batch of flat observations
        ``(..., obs_dim)`` to achieved subgoals ``(..., subgoal_dim)``. Must be picklable to save a model.
    :param low_observation_indices: indices into ``observation["observation"]`` that the lowest level observes.
        Default: the whole observation.
    """

    def __init__(
        self,
        space: spaces.Box,
        thresholds: float | Sequence[float] | np.ndarray,
        groups: Sequence[Sequence[int]] | None = None,
        indices: Sequence[int] | None = None,
        achieved_subgoal_fn: AchievedSubgoalFn | None = None,
        low_observation_indices: Sequence[int] | None = None,
    ) -> None:
        if not isinstance(space, spaces.Box) or len(space.shape) != 1:
            raise ValueError(f"The subgoal space must be a 1-D gymnasium.spaces.Box, got {space!r}.")
        if not (np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high))):
            raise ValueError(
                "The subgoal space needs finite bounds: the higher level's actions are mapped onto them. "
                f"Got low={space.low}, high={space.high}."
            )
        if (indices is None) == (achieved_subgoal_fn is None):
            raise ValueError(
                "Give exactly one of `indices` (entries of observation['observation'] that form the achieved "
                "subgoal) or `achieved_subgoal_fn` (a function from observations to achieved subgoals)."
            )
        self.space = space
        self.subgoal_dim = int(space.shape[0])
        if groups is None:
            groups = [[dim] for dim in range(self.subgoal_dim)]
        self.groups = [list(map(int, group)) for group in groups]
        covered = sorted(dim for group in self.groups for dim in group)
        if covered != list(range(self.subgoal_dim)):
            raise ValueError(
                f"`groups` must cover each of the {self.subgoal_dim} subgoal dimensions exactly once, "
                f"got {self.groups}."
            )
        thresholds_array = np.asarray(thresholds, dtype=np.float64)
        if thresholds_array.ndim == 0:
            thresholds_array = np.full(len(self.groups), float(thresholds_array))
        if thresholds_array.shape != (len(self.groups),):
            raise ValueError(
                f"`thresholds` must hold one value per group of subgoal dimensions ({len(self.groups)} groups: "
                f"{self.groups}), got shape {thresholds_array.shape}. Pass one threshold per group or a scalar."
            )
        if np.any(thresholds_array <= 0):
            raise ValueError(f"Achievement thresholds must be positive, got {thresholds_array}.")
        self.thresholds = thresholds_array
        self.indices = None if indices is None else np.asarray(indices, dtype=np.int64)
        if self.indices is not None and self.indices.shape != (self.subgoal_dim,):
            raise ValueError(
                f"`indices` must select {self.subgoal_dim} entries (the subgoal space's size), got {len(self.indices)}."
            )
        self.achieved_subgoal_fn = achieved_subgoal_fn
        self.low_observation_indices = (
            None if low_observation_indices is None else np.asarray(low_observation_indices, dtype=np.int64)
        )
        # One-hot matrix summing squared differences per group, for a vectorised criterion.
        self._group_matrix = np.zeros((self.subgoal_dim, len(self.groups)))
        for group_index, group in enumerate(self.groups):
            self._group_matrix[group, group_index] = 1.0

    def __repr__(self) -> str:
        source = f"indices={self.indices.tolist()}" if self.indices is not None else "achieved_subgoal_fn=..."
        thresholds = self.thresholds.tolist()
        return f"SubgoalSpec(dim={self.subgoal_dim}, groups={self.groups}, thresholds={thresholds}, {source})"

    @classmethod
    def from_env(cls, env: Any) -> SubgoalSpec:
        """
        Read the spec that an environment declares as ``env.unwrapped.subgoal_spec``.

        :param env: a gymnasium env or an SB3 VecEnv
        :return: the env's subgoal spec
        """
        spec = None
        if hasattr(env, "get_attr"):  # VecEnv
            try:
                spec = env.get_attr("subgoal_spec", indices=[0])[0]
            except AttributeError:
                spec = None
        else:
            spec = getattr(getattr(env, "unwrapped", env), "subgoal_spec", None)
        if spec is None:
            raise ValueError(
                "No subgoal specification: the environment has no `subgoal_spec` attribute. Pass "
                "`subgoal_spec=SubgoalSpec(space=..., thresholds=..., indices=...)` to the algorithm, or set "
                "`subgoal_spec` on the unwrapped environment."
            )
        if not isinstance(spec, SubgoalSpec):
            raise TypeError(f"`subgoal_spec` must be a sb3_hits.SubgoalSpec, got {type(spec).__name__}.")
        return spec

    def achieved_subgoal(self, observation: np.ndarray) -> np.ndarray:
        """
        f_G: the achieved subgoal of (a batch of) flat observations.

        :param observation: ``observation["observation"]`` of shape ``(..., obs_dim)``
        :return: achieved subgoals of shape ``(..., subgoal_dim)`` in float32
        """
        if self.indices is not None:
            return np.asarray(observation[..., self.indices], dtype=np.float32)
        assert self.achieved_subgoal_fn is not None
        return np.asarray(self.achieved_subgoal_fn(observation), dtype=np.float32)

    def low_observation(self, observation: np.ndarray) -> np.ndarray:
        """
        The part of (a batch of) flat observations that the lowest level observes.

        :param observation: ``observation["observation"]`` of shape ``(..., obs_dim)``
        :return: the lowest level's observation
        """
        if self.low_observation_indices is None:
            return np.asarray(observation, dtype=np.float32)
        return np.asarray(observation[..., self.low_observation_indices], dtype=np.float32)

    def distances(self, achieved_subgoal: np.ndarray, subgoal: np.ndarray) -> np.ndarray:
        """
        L2 distance per group.

        :param achieved_subgoal: shape ``(..., subgoal_dim)``
        :param subgoal: shape ``(..., subgoal_dim)``
        :return: shape ``(..., n_groups)``
        """
        squared = np.square(np.asarray(achieved_subgoal, dtype=np.float64) - np.asarray(subgoal, dtype=np.float64))
        return np.sqrt(squared @ self._group_matrix)

    def is_achieved(self, achieved_subgoal: np.ndarray, subgoal: np.ndarray) -> np.ndarray:
        """
        Whether every group is closer than its threshold.

        :param achieved_subgoal: shape ``(..., subgoal_dim)``
        :param subgoal: shape ``(..., subgoal_dim)``
        :return: boolean array of shape ``(...)``
        """
        return np.all(self.distances(achieved_subgoal, subgoal) < self.thresholds, axis=-1)

    def scale(self, subgoal: np.ndarray) -> np.ndarray:
        """Map subgoals to [-1, 1] (clipped), the higher level's action range."""
        low, high = self.space.low, self.space.high
        return np.clip(2.0 * (subgoal - low) / (high - low) - 1.0, -1.0, 1.0).astype(np.float32)

    def unscale(self, scaled_subgoal: np.ndarray) -> np.ndarray:
        """Map actions in [-1, 1] to subgoals within the Box bounds."""
        low, high = self.space.low, self.space.high
        return (low + 0.5 * (np.clip(scaled_subgoal, -1.0, 1.0) + 1.0) * (high - low)).astype(np.float32)

    def check_observation_space(self, observation_space: spaces.Space) -> None:
        """
        Raise a clear error when the spec does not fit the environment's observations.

        :param observation_space: the env's observation space
        """
        check_goal_observation_space(observation_space)
        assert isinstance(observation_space, spaces.Dict)
        flat_space = observation_space["observation"]
        assert isinstance(flat_space, spaces.Box)
        obs_dim = int(np.prod(flat_space.shape))
        for name, index_array in (("indices", self.indices), ("low_observation_indices", self.low_observation_indices)):
            if index_array is not None and (index_array.min() < -obs_dim or index_array.max() >= obs_dim):
                raise ValueError(
                    f"SubgoalSpec.{name}={index_array.tolist()} is out of range for observation['observation'] "
                    f"of size {obs_dim}."
                )
        sample = np.asarray(flat_space.sample(), dtype=np.float32)
        achieved = self.achieved_subgoal(sample)
        if achieved.shape != (self.subgoal_dim,):
            raise ValueError(
                f"f_G maps an observation of shape {sample.shape} to shape {achieved.shape}, but the subgoal space "
                f"has shape ({self.subgoal_dim},). Fix `indices` / `achieved_subgoal_fn` or the subgoal space."
            )


def check_goal_observation_space(observation_space: spaces.Space) -> None:
    """
    Raise a clear error unless the space is a goal-based Dict space with flat Box entries.

    :param observation_space: the env's observation space
    """
    required = ("observation", "achieved_goal", "desired_goal")
    if not isinstance(observation_space, spaces.Dict) or any(key not in observation_space.spaces for key in required):
        raise ValueError(
            "Hierarchical agents need a goal-based environment: a gymnasium.spaces.Dict observation space with the "
            f"keys {required} (got {observation_space!r}). Wrap the env so that it exposes these keys and a "
            "vectorised `compute_reward(achieved_goal, desired_goal, info)`."
        )
    for key in required:
        sub_space = observation_space[key]
        if not isinstance(sub_space, spaces.Box) or len(sub_space.shape) != 1:
            raise ValueError(f"observation_space['{key}'] must be a 1-D Box, got {sub_space!r}.")


class SubgoalRenderMixin:
    """
    Lets an algorithm tell the environment which (timed) subgoal the lower level pursues, so that
    ``render()`` can draw it.

    The hierarchical algorithms call ``env.unwrapped.show_subgoal(subgoal, delta_t)`` whenever a new subgoal
    is emitted and the env renders. ``delta_t`` is the time until the subgoal is due (``None`` for a subgoal
    without time, as in HAC); the env counts it down by one per ``step``.
    """

    _shown_subgoal: np.ndarray | None = None
    _shown_subgoal_time_left: float | None = None

    def show_subgoal(self, subgoal: np.ndarray | None, delta_t: float | None = None) -> None:
        """
        Set the subgoal that ``render()`` draws.

        :param subgoal: a point of the env's subgoal space, or ``None`` to draw nothing
        :param delta_t: env steps until the subgoal is due, or ``None`` for an untimed subgoal
        """
        self._shown_subgoal = None if subgoal is None else np.asarray(subgoal, dtype=np.float64).copy()
        self._shown_subgoal_time_left = None if delta_t is None else float(delta_t)

    def _tick_shown_subgoal(self) -> None:
        """Count the shown subgoal's time down by one env step (call once per ``step``)."""
        if self._shown_subgoal_time_left is not None:
            self._shown_subgoal_time_left -= 1.0

    def _clear_shown_subgoal(self) -> None:
        """Forget the shown subgoal (call in ``reset``)."""
        self._shown_subgoal = None
        self._shown_subgoal_time_left = None
