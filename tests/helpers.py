"""Test helpers: drive a hierarchy step by step with chosen actions."""

from __future__ import annotations

from typing import Any

import numpy as np
from dynamic_goal_env import make_gate_env

from sb3_hits import HiTS


def force_actions(model: Any, actions: dict[int, np.ndarray | None], calls: list | None = None) -> None:
    """Replace the scaled actions of the given levels by constants (others act as usual)."""
    original = model._level_actions

    def forced(level, observation, deterministic, explore):
        if calls is not None:
            calls.append((level, np.array(deterministic, dtype=bool).copy()))
        value = actions.get(level)
        if value is None:
            return original(level, observation, deterministic, explore)
        rows = len(next(iter(observation.values())))
        return np.tile(np.asarray(value, dtype=np.float32), (rows, 1))

    model._level_actions = forced


def start_rollout(model: Any) -> None:
    """Prepare a model for calling ``_rollout_step`` directly."""
    model._setup_learn(total_timesteps=10_000, callback=None)
    model._rollout = model._new_rollout()
    model._set_level_loggers()


def step(model: Any, n_steps: int) -> None:
    for _ in range(n_steps):
        model._rollout_step()
        model.num_timesteps += model.env.num_envs


def make_static_hits(env: Any = None, **kwargs: Any) -> HiTS:
    """HiTS on the gate env with the gate always open (x starts at -0.4, moves 0.1 · a per step), or on ``env``."""
    defaults: dict[str, Any] = dict(
        subgoal_budget=2,
        delta_t_max=10.0,
        testing_fraction=0.0,
        random_action_fraction=0.0,
        learner_kwargs=dict(buffer_size=1000, learning_starts=10**9),
        seed=0,
    )
    defaults.update(kwargs)
    return HiTS("MultiInputPolicy", env if env is not None else make_gate_env(gate=False), **defaults)
