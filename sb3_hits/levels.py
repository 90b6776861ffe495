"""A hierarchy's levels as objects, and the records an episode engine keeps per env: what HiTS and HAC share."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from sb3_hits.buffers import HierarchicalReplayBuffer, stack_observations

# (observation, deterministic) -> actions in the level's squashed range [-1, 1], one row per observation.
ScriptedActions = Callable[[dict[str, np.ndarray], np.ndarray], np.ndarray]


class LevelTransition(NamedTuple):
    """One transition of a level: an env step for level 0, one subgoal (or timed subgoal) above it."""

    observation: dict[str, np.ndarray]
    next_observation: dict[str, np.ndarray]
    action: np.ndarray
    reward: float
    # The level's goal holds (or the env ended its episode): no bootstrap.
    terminal: bool
    # Env steps the transition lasted (higher levels' rewards for hindsight goals depend on it).
    segment_steps: float = 1.0


@dataclass
class LevelEpisode:
    """A level's transitions while it pursues one goal (its HER episode), and its testing-penalty transitions."""

    transitions: list[LevelTransition] = field(default_factory=list)
    penalties: list[LevelTransition] = field(default_factory=list)


@dataclass
class Level:
    """
    One level of a hierarchy: its SB3 learner (with its :class:`~sb3_hits.buffers.HierarchicalReplayBuffer`) and
    how the hierarchy trains it and lets it act.

    :param learner: the level's SB3 off-policy learner
    :param gradient_steps: gradient steps per env step (may be fractional)
    :param learning_starts: env steps before the level trains
    :param uniform_warmup: before ``learning_starts``, act uniformly at random (else with the untrained policy)
    :param gradient_step_credit: gradient steps earned but not yet taken (the fraction carried over)
    :param scripted_actions: ``(observation, deterministic) -> actions`` in ``[-1, 1]`` taken instead of the
        learner's (no exploration noise): scripted levels for tests and demonstrations; ``None``: the learner acts
    """

    learner: OffPolicyAlgorithm
    gradient_steps: float = 1.0
    learning_starts: int = 0
    uniform_warmup: bool = True
    gradient_step_credit: float = 0.0
    scripted_actions: ScriptedActions | None = None

    @property
    def replay_buffer(self) -> HierarchicalReplayBuffer:
        """The level's replay buffer."""
        buffer = self.learner.replay_buffer
        assert isinstance(buffer, HierarchicalReplayBuffer)
        return buffer

    def warming_up(self, num_timesteps: int) -> bool:
        """Whether the hierarchy is still before this level's ``learning_starts``."""
        return num_timesteps < self.learning_starts

    def train(self, env_steps: int, num_timesteps: int, progress_remaining: float) -> None:
        """
        Earn ``gradient_steps · env_steps`` gradient steps and take the whole ones.

        Steps taken before ``learning_starts`` or while the level has nothing to sample earn none, as in the
        original: banking them would spend a whole episode's worth of updates on the level's first transitions.

        :param env_steps: env steps since the last call
        :param num_timesteps: the hierarchy's env steps so far
        :param progress_remaining: SB3's remaining progress (for learning-rate schedules)
        """
        self.gradient_step_credit += self.gradient_steps * env_steps
        if self.warming_up(num_timesteps) or self.replay_buffer.n_sampleable == 0:
            self.gradient_step_credit = 0.0
            return
        gradient_steps = int(self.gradient_step_credit)
        if gradient_steps == 0:
            return
        self.gradient_step_credit -= gradient_steps
        self.learner._current_progress_remaining = progress_remaining
        self.learner.train(gradient_steps=gradient_steps, batch_size=self.learner.batch_size)
        self.learner.num_timesteps = num_timesteps

    def store_episode(self, episode: LevelEpisode) -> None:
        """
        Store a level's episode: its transitions as one HER episode, then each penalty transition alone (never
        relabeled). An episode's last transition bootstraps unless it is terminal.

        :param episode: the episode
        """
        if episode.transitions:
            self._store(episode.transitions, hindsight=True)
        for penalty in episode.penalties:
            self._store([penalty], hindsight=False)

    def _store(self, transitions: list[LevelTransition], hindsight: bool) -> None:
        length = len(transitions)
        dones = np.array([transition.terminal for transition in transitions], dtype=bool)
        timeouts = np.zeros(length, dtype=bool)
        if not dones[-1]:
            dones[-1] = True  # the end of the level's episode without reaching its goal: bootstrap
            timeouts[-1] = True
        self.replay_buffer.add_episode(
            observations=stack_observations([transition.observation for transition in transitions]),
            next_observations=stack_observations([transition.next_observation for transition in transitions]),
            actions=np.stack([transition.action for transition in transitions]),
            rewards=np.array([transition.reward for transition in transitions], dtype=np.float32),
            dones=dones,
            timeouts=timeouts,
            hindsight=np.full(length, hindsight),
            segment_steps=np.array([transition.segment_steps for transition in transitions], dtype=np.float32),
        )

    def saved_state(self) -> dict[str, Any]:
        """What a saved model keeps of the level beside its networks (the keys of every version so far)."""
        return {
            "_n_updates": self.learner._n_updates,
            "num_timesteps": self.learner.num_timesteps,
            "_gradient_step_credit": self.gradient_step_credit,
        }

    def restore_state(self, state: dict[str, Any]) -> None:
        """
        Restore :meth:`saved_state`.

        :param state: the saved state
        """
        for key, value in state.items():
            if key == "_gradient_step_credit":
                self.gradient_step_credit = float(value)
            else:
                setattr(self.learner, key, value)


@dataclass
class EpisodeTally:
    """One env's running episode: its return, length and whether it succeeded."""

    episode_return: float = 0.0
    episode_length: int = 0
    episode_success: bool = False

    def add_step(self, reward: float, success: bool) -> None:
        """
        Count one env step.

        :param reward: the env reward
        :param success: whether the step counts as a success
        """
        self.episode_return += reward
        self.episode_length += 1
        self.episode_success |= success


class RolloutStats:
    """Windows of per-segment statistics for the hierarchy's logs."""

    def __init__(self, window: int) -> None:
        self.subgoal_achieved: deque[float] = deque(maxlen=window)
        self.delta_t: deque[float] = deque(maxlen=window)
        self.testing_missed: deque[float] = deque(maxlen=window)

    def record(self, logger: Logger, prefix: str = "hierarchy/") -> None:
        for name, values in (
            ("subgoal_achievement_rate", self.subgoal_achieved),
            ("mean_delta_t", self.delta_t),
            ("testing_penalty_rate", self.testing_missed),
        ):
            if values:
                logger.record(prefix + name, float(np.mean(values)))

    def record_test(self, episode: LevelEpisode, missed: bool, penalty: LevelTransition) -> None:
        """
        A tested subgoal was judged: count it, and penalize its level's action if the subgoal was missed.

        :param episode: the episode of the level that emitted the subgoal
        :param missed: the subgoal came due (or its level used all its actions) without being reached
        :param penalty: the penalty transition stored if it was missed
        """
        self.testing_missed.append(float(missed))
        if missed:
            episode.penalties.append(penalty)


class Rollout:
    """
    Per-env state of a hierarchy's training rollout: its running episodes and the logs' statistics; subclasses
    add the algorithm's own state and what :meth:`restart` clears.

    :param n_envs: envs of the VecEnv
    :param window: episodes and segments averaged in the logs
    """

    def __init__(self, n_envs: int, window: int) -> None:
        self.tallies = [EpisodeTally() for _ in range(n_envs)]
        self.stats = RolloutStats(window)

    def restart(self, env_index: int) -> None:
        """
        Start a new episode in env ``env_index``.

        :param env_index: the env
        """
        self.tallies[env_index] = EpisodeTally()
