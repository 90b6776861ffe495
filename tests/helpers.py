"""Test helpers: drive a hierarchy step by step with chosen actions."""

from __future__ import annotations

from typing import Any

import numpy as np
from dynamic_goal_env import make_gate_env

from sb3_hits import HiTS


def force_actions(model: Any, actions: dict[int, np.ndarray | None], calls: list | None = None) -> None:
    """
    Script the given levels to take constant scaled actions (through each level's public ``scripted_actions``);
    the others act as their learners do. With ``calls``, every level is scripted (the unforced ones with zeros)
    and each call's ``(level, deterministic)`` is recorded.
    """
    for index, level in enumerate(model.hierarchy_levels):
        value = actions.get(index)
        if value is None and calls is None:
            continue
        constant = np.zeros(level.learner.action_space.shape) if value is None else np.asarray(value)

        def scripted(observation, deterministic, index=index, constant=constant):
            if calls is not None:
                calls.append((index, np.array(deterministic, dtype=bool).copy()))
            rows = len(next(iter(observation.values())))
            return np.tile(constant.astype(np.float32), (rows, 1))

        level.scripted_actions = scripted


def start_rollout(model: Any) -> None:
    """Start a rollout without stepping (``learn`` of 0 steps): the envs are reset and told the episode rules."""
    model.learn(0, reset_num_timesteps=False)


def step(model: Any, n_steps: int) -> None:
    """Go on with the rollout for ``n_steps`` env steps of every env (``learn`` without resetting)."""
    model.learn(n_steps * model.env.num_envs, reset_num_timesteps=False)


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
