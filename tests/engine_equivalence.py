"""
Short seeded trainings of HiTS and HAC whose observable numbers pin the hierarchies' behaviour.

``python tests/engine_equivalence.py`` writes them to ``tests/fixtures/engine_equivalence.json``;
``tests/test_engine_equivalence.py`` runs the same trainings and compares. Regenerate the fixture only for a
change that is meant to alter what the algorithms do.
"""

from __future__ import annotations

import hashlib
import json
import pathlib
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th

FIXTURE = pathlib.Path(__file__).parent / "fixtures" / "engine_equivalence.json"

# Small learners: the numbers, not the learning, are what is pinned.
LEARNER_KWARGS: dict[str, Any] = {
    "buffer_size": 20_000,
    "batch_size": 32,
    "learning_rate": 1e-3,
    "learning_starts": 300,
    "gradient_steps": 0.25,
    "policy_kwargs": {"net_arch": [16, 16]},
}


def interrupting_momentum_gate() -> gym.Env:
    """MomentumGate-v1 whose env ends the current subgoal whenever the cart crosses x = 0 (as Tennis2D at a bounce)."""
    import sb3_hits_envs  # noqa: F401  (registers the envs)
    from sb3_hits.wrappers import InterruptSubgoal

    return InterruptSubgoal(
        gym.make("MomentumGate-v1"), lambda observation, info: abs(observation["observation"][0]) < 0.05
    )


def _runs() -> dict[str, tuple[str, Callable[[], Any], dict[str, Any], int]]:
    """Per run: the algorithm, the env factory, its arguments and the env steps."""
    import sb3_hits_envs  # noqa: F401

    return {
        "hits_momentum_gate": (
            "HiTS",
            lambda: gym.make("MomentumGate-v1"),
            {"subgoal_budget": None, "delta_t_max": 20.0, "low_kwargs": {"hindsight_sampling": "pair"}},
            1500,
        ),
        "hits_drawbridge": (
            "HiTS",
            lambda: gym.make("Drawbridge-v1"),
            {"subgoal_budget": 5, "delta_t_cost": 2.0, "deterministic_testing": False},
            2000,
        ),
        "hits_interrupted": (
            "HiTS",
            interrupting_momentum_gate,
            {"subgoal_budget": 6, "low_kwargs": {"fractional_time_left": True}},
            1200,
        ),
        "hac_momentum_gate": (
            "HAC",
            lambda: gym.make("MomentumGate-v1"),
            {"n_levels": 3, "subgoal_budget": 4, "max_actions": 5},
            1200,
        ),
        "hac_drawbridge": (
            "HAC",
            lambda: gym.make("Drawbridge-v1"),
            {"subgoal_budget": 5, "deterministic_testing": False},
            2000,
        ),
        "hac_interrupted": ("HAC", interrupting_momentum_gate, {"subgoal_budget": 5}, 1200),
    }


def _array_digest(array: np.ndarray) -> dict[str, Any]:
    values = np.asarray(array, dtype=np.float64)
    return {
        "sum": float(values.sum()),
        "abs_sum": float(np.abs(values).sum()),
        "weighted": float((values.reshape(len(values), -1).sum(axis=1) * np.arange(1, len(values) + 1)).sum()),
    }


def _buffer_digest(buffer: Any) -> dict[str, Any]:
    n = buffer.buffer_size if buffer.full else buffer.pos
    digest: dict[str, Any] = {"n": int(n), "n_sampleable": int(buffer.n_sampleable)}
    for key, value in buffer.observations.items():
        digest[f"obs/{key}"] = _array_digest(value[:n])
    for key, value in buffer.next_observations.items():
        digest[f"next_obs/{key}"] = _array_digest(value[:n])
    for name in ("actions", "rewards", "dones", "timeouts", "hindsight", "segment_steps", "ep_length"):
        digest[name] = _array_digest(getattr(buffer, name)[:n])
    exact = np.concatenate([buffer.rewards[:n].ravel(), buffer.dones[:n].ravel(), buffer.timeouts[:n].ravel()])
    digest["flags_sha1"] = hashlib.sha1(np.ascontiguousarray(exact, dtype=np.float32).tobytes()).hexdigest()
    if n:
        np.random.seed(123)
        batch = buffer.sample(64)
        digest["batch"] = {
            "rewards": float(batch.rewards.sum()),
            "dones": float(batch.dones.sum()),
            "actions": float(batch.actions.sum()),
            **{f"obs/{key}": float(value.sum()) for key, value in batch.observations.items()},
        }
    return digest


def run(name: str) -> dict[str, Any]:
    """One training's observable numbers."""
    from sb3_hits import HAC, HiTS
    from sb3_hits.evaluation import evaluate_hierarchy

    th.set_num_threads(1)
    algorithm, make_env, kwargs, steps = _runs()[name]
    algorithm_class = {"HiTS": HiTS, "HAC": HAC}[algorithm]
    model = algorithm_class(
        "MultiInputPolicy",
        make_env(),
        learner_kwargs=dict(LEARNER_KWARGS),
        stats_window_size=10_000,
        seed=0,
        device="cpu",
        **kwargs,
    )
    model.learn(steps)
    episodes = list(model.ep_info_buffer)
    result: dict[str, Any] = {
        "num_timesteps": int(model.num_timesteps),
        "episodes": int(model._episode_num),
        "episode_returns": [float(info["r"]) for info in episodes],
        "episode_lengths": [int(info["l"]) for info in episodes],
        "successes": [float(success) for success in model.ep_success_buffer],
        "stats": {name: [float(np.sum(values)), len(values)] for name, values in vars(model._rollout.stats).items()},
        "levels": [],
    }
    for learner in model.levels:
        parameters = [parameter.detach().double() for parameter in learner.policy.parameters()]
        result["levels"].append(
            {
                "n_updates": int(learner._n_updates),
                "parameter_sum": float(sum(parameter.sum() for parameter in parameters)),
                "parameter_abs_sum": float(sum(parameter.abs().sum() for parameter in parameters)),
                "buffer": _buffer_digest(learner.replay_buffer),
            }
        )
    evaluation = evaluate_hierarchy(model, make_env(), n_eval_episodes=2, deterministic=True, seed=7)
    result["evaluation"] = {key: evaluation[key] for key in ("returns", "lengths", "successes")}
    evaluation = evaluate_hierarchy(model, make_env(), n_eval_episodes=1, deterministic=False, seed=8)
    result["stochastic_evaluation"] = {key: evaluation[key] for key in ("returns", "lengths")}
    return result


def run_all() -> dict[str, Any]:
    return {name: run(name) for name in _runs()}


if __name__ == "__main__":
    FIXTURE.parent.mkdir(exist_ok=True)
    FIXTURE.write_text(json.dumps(run_all(), indent=1, sort_keys=True) + "\n")
    print(f"wrote {FIXTURE}")
