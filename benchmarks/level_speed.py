"""
What one action costs the JAX learner: :meth:`~sb3_hits.jax_sac.JaxSAC.act_numpy` (the actor's forward pass in
NumPy) against the same computation as one compiled JAX call, per level of HiTS on the paper's envs.

Usage::

    python benchmarks/acting_speed.py                                   # Platforms, the ant, Tennis (~1 min)
    python benchmarks/acting_speed.py --envs Tennis2D-v1 --calls 5000 --output acting_speed

Hierarchies act one env step at a time, with one row per env: at that size a compiled call's dispatch costs more
than the small actor's arithmetic. Both paths get the same observation (one row) and the level's networks from
its ``rl_zoo_hyperparams/hits.yml`` entry; sampled actions (training) and the mean action (evaluation) are timed
separately. Rounds alternate the two paths; the table gives the best round of each (µs per call) and their
ratio. Results go to ``benchmarks/results/<output>.md``.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import platform
import sys
import time
from collections.abc import Callable
from functools import partial
from typing import Any

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import jax
import jax.numpy as jnp
import numpy as np
import torch as th

from sb3_hits.jax_sac import GaussianActor, JaxSAC

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import reproduce

RESULTS = pathlib.Path(__file__).resolve().parent / "results"
ENVS = ("Platforms-v1", "AntFourRooms-v1", "Tennis2D-v1")


def compiled_act(
    params: Any, observations: jax.Array, key: jax.Array, deterministic: jax.Array, actor_def: GaussianActor
) -> tuple[jax.Array, jax.Array]:
    """The action as one compiled call: ``tanh(mean)`` where ``deterministic``, else a sample; and the next key."""
    key, noise_key = jax.random.split(key)
    mean, log_std = actor_def.apply(params, observations, method="gaussian")
    noise = jax.random.normal(noise_key, mean.shape, dtype=mean.dtype)
    sampled = jnp.tanh(mean + noise * jnp.exp(log_std))
    return jnp.where(deterministic[:, None], jnp.tanh(mean), sampled), key


def level_calls(learner: JaxSAC, deterministic: bool) -> dict[str, Callable[[], Any]]:
    """The two ways of acting on one observation of the level, as calls without arguments."""
    space = learner.observation_space
    observation = {name: np.stack([entry.sample()]) for name, entry in space.spaces.items()}  # type: ignore[attr-defined]
    compiled = jax.jit(partial(compiled_act, actor_def=learner._actor_def))
    state = {"key": jax.random.PRNGKey(0)}
    mask = np.array([deterministic])

    def compiled_call() -> None:
        flat = learner._flat_observations(observation)
        actions, state["key"] = compiled(learner.policy.actor_state.params, flat, state["key"], mask)
        np.asarray(actions)

    return {"numpy": lambda: learner.act_numpy(observation, deterministic), "compiled": compiled_call}


def best_microseconds(calls: dict[str, Callable[[], Any]], n_calls: int, rounds: int) -> dict[str, float]:
    """The best round's µs per call of each path, rounds alternating the paths (after a warm-up that compiles)."""
    for call in calls.values():
        for _ in range(50):
            call()
    best = dict.fromkeys(calls, float("inf"))
    for _ in range(rounds):
        for name, call in calls.items():
            start = time.perf_counter()
            for _ in range(n_calls):
                call()
            best[name] = min(best[name], (time.perf_counter() - start) / n_calls * 1e6)
    return best


def measure_env(env_id: str, n_calls: int, rounds: int) -> list[dict[str, Any]]:
    """Rows of the table for every level of HiTS on ``env_id`` (its zoo entry, the JAX learner)."""
    model = reproduce.make_model("hits", env_id, 0, reproduce.load_settings("hits", env_id), learner="jax")
    rows = []
    for level, learner in enumerate(model.levels):
        for deterministic in (False, True):
            times = best_microseconds(level_calls(learner, deterministic), n_calls, rounds)
            rows.append(
                {
                    "env": env_id,
                    "level": level,
                    "net": learner.policy.net_arch_pi,
                    "actions": "mean" if deterministic else "sampled",
                    **times,
                }
            )
    return rows


def table(rows: list[dict[str, Any]], command: str) -> str:
    lines = [
        "# What one action costs the JAX learner",
        "",
        f"Command: `{command}`",
        f"Machine: {platform.machine()}, JAX {jax.__version__}, one XLA thread.",
        "",
        "Best round, µs per call of one observation row: `act_numpy` (NumPy forward pass) against the same "
        "action as one compiled JAX call.",
        "",
        "| env | level | actor net | actions | NumPy µs | compiled µs | compiled / NumPy |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['env']} | {row['level']} | {row['net']} | {row['actions']} | {row['numpy']:.0f} | "
            f"{row['compiled']:.0f} | {row['compiled'] / row['numpy']:.1f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=list(ENVS), choices=ENVS)
    parser.add_argument("--calls", type=int, default=2000, help="calls per round and path")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--output", default="acting_speed", help="results/<output>.md")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    rows = [row for env_id in args.envs for row in measure_env(env_id, args.calls, args.rounds)]
    command = "python benchmarks/acting_speed.py" + "".join(
        f" --{name} {' '.join(map(str, value)) if isinstance(value, list) else value}"
        for name, value in vars(args).items()
    )
    text = table(rows, command)
    (RESULTS / f"{args.output}.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
