"""
What acting and replay sampling cost a level of the JAX learner, per level of HiTS on the paper's envs, each
against the way it was done before.

Usage::

    python benchmarks/level_speed.py                        # Platforms, the ant, Tennis (~3 min)
    python benchmarks/level_speed.py --envs Tennis2D-v1 --calls 5000 --transitions 2000000

Both parts build HiTS with the env's ``rl_zoo_hyperparams/hits.yml`` entry and ``learner="jax"``. Rounds
alternate the two ways; the tables give the best round of each and their ratio. Results go to
``benchmarks/results/<output>.md``.

- **Acting.** Hierarchies act one env step at a time, with one row per env: at that size a compiled call's
  dispatch costs more than the small actor's arithmetic. :meth:`~sb3_hits.jax_sac.JaxSAC.act_numpy` (the
  forward pass in NumPy) against the same action as one compiled JAX call, on one observation; sampled actions
  (training) and the mean action (evaluation) apart. µs per call.
- **Replay sampling.** The rows of one ``train`` chunk (64 batches) drawn from a buffer holding
  ``--transitions`` random transitions (in episodes of 100 steps for level 0, 20 for level 1), and stacked into
  the compiled update's input: the buffer gathering rows with ``np.take``
  (:func:`~sb3_hits.buffers.rows_at`) against fancy indexing (``array[positions, 0]``). ms per gradient step.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import platform
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from functools import partial
from typing import Any

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import jax
import jax.numpy as jnp
import numpy as np
import torch as th

from sb3_hits import buffers
from sb3_hits.jax_sac import SAMPLE_CHUNK, GaussianActor, JaxSAC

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


def fancy_rows_at(array: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """The buffer's gather before :func:`~sb3_hits.buffers.rows_at`: fancy indexing, copied."""
    return array[positions, 0].copy()


@contextmanager
def gathering_with(gather: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> Iterator[None]:
    """The buffers gather rows with ``gather`` inside the block."""
    original = buffers.rows_at
    buffers.rows_at = gather
    try:
        yield
    finally:
        buffers.rows_at = original


def fill_buffer(learner: JaxSAC, n_transitions: int, episode_length: int, seed: int = 0) -> None:
    """Store ``n_transitions`` random transitions in the level's buffer, in episodes of ``episode_length``."""
    generator = np.random.default_rng(seed)
    space = learner.observation_space
    action_dim = int(np.prod(learner.action_space.shape))  # type: ignore[arg-type]

    def observations() -> dict[str, np.ndarray]:
        return {
            name: generator.uniform(-1.0, 1.0, size=(episode_length, *entry.shape)).astype(np.float32)
            for name, entry in space.spaces.items()  # type: ignore[attr-defined]
        }

    dones = np.zeros(episode_length, dtype=bool)
    dones[-1] = True
    for _ in range(n_transitions // episode_length):
        learner.replay_buffer.add_episode(  # type: ignore[union-attr]
            observations(),
            observations(),
            generator.uniform(-1.0, 1.0, size=(episode_length, action_dim)).astype(np.float32),
            -np.ones(episode_length, dtype=np.float32),
            dones,
        )


def sampling_calls(learner: JaxSAC) -> dict[str, Callable[[], Any]]:
    """One chunk's sampling and stacking, with the buffer gathering by ``np.take`` and by fancy indexing."""

    def chunk() -> None:
        next(iter(learner._replay_chunks(SAMPLE_CHUNK, learner.batch_size)))

    def fancy_chunk() -> None:
        with gathering_with(fancy_rows_at):
            chunk()

    return {"take": chunk, "fancy": fancy_chunk}


def level_rows(env_id: str, n_calls: int, rounds: int, n_transitions: int) -> tuple[list[dict], list[dict]]:
    """The acting and the sampling rows of every level of HiTS on ``env_id``."""
    model = reproduce.make_model("hits", env_id, 0, reproduce.load_settings("hits", env_id), learner="jax")
    acting, sampling = [], []
    for level, learner in enumerate(model.levels):
        described = {"env": env_id, "level": level, "net": learner.policy.net_arch_pi}
        for deterministic in (False, True):
            times = best_microseconds(level_calls(learner, deterministic), n_calls, rounds)
            acting.append({**described, "actions": "mean" if deterministic else "sampled", **times})
        fill_buffer(learner, n_transitions, episode_length=100 if level == 0 else 20)
        times = best_microseconds(sampling_calls(learner), max(1, n_calls // 200), rounds)
        per_step = {name: value / 1e3 / SAMPLE_CHUNK for name, value in times.items()}
        sampling.append({**described, "batch": learner.batch_size, **per_step})
        learner.replay_buffer = None  # frees the filled buffer before the next level's
    return acting, sampling


def table(acting: list[dict[str, Any]], sampling: list[dict[str, Any]], command: str, n_transitions: int) -> str:
    lines = [
        "# What acting and replay sampling cost a level of the JAX learner",
        "",
        f"Command: `{command}`",
        f"Machine: {platform.machine()}, JAX {jax.__version__}, NumPy {np.__version__}, one XLA thread.",
        "",
        "## Acting",
        "",
        "Best round, µs per call of one observation row: `act_numpy` (NumPy forward pass) against the same "
        "action as one compiled JAX call.",
        "",
        "| env | level | actor net | actions | NumPy µs | compiled µs | compiled / NumPy |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in acting:
        lines.append(
            f"| {row['env']} | {row['level']} | {row['net']} | {row['actions']} | {row['numpy']:.0f} | "
            f"{row['compiled']:.0f} | {row['compiled'] / row['numpy']:.1f} |"
        )
    lines += [
        "",
        "## Replay sampling",
        "",
        f"Best round, ms per gradient step: one chunk of {SAMPLE_CHUNK} batches drawn from {n_transitions:.0e} "
        "stored transitions and stacked for the update, the buffer gathering rows with `np.take` against fancy "
        "indexing.",
        "",
        "| env | level | batch | np.take ms | fancy indexing ms | fancy / np.take |",
        "|---|---|---|---|---|---|",
    ]
    for row in sampling:
        lines.append(
            f"| {row['env']} | {row['level']} | {row['batch']} | {row['take']:.3f} | {row['fancy']:.3f} | "
            f"{row['fancy'] / row['take']:.1f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=list(ENVS), choices=ENVS)
    parser.add_argument("--calls", type=int, default=2000, help="action calls per round and way (a 200th as chunks)")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--transitions", type=int, default=1_000_000, help="transitions stored per level's buffer")
    parser.add_argument("--output", default="level_speed", help="results/<output>.md")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    acting, sampling = [], []
    for env_id in args.envs:
        env_acting, env_sampling = level_rows(env_id, args.calls, args.rounds, args.transitions)
        acting += env_acting
        sampling += env_sampling
    command = "python benchmarks/level_speed.py" + "".join(
        f" --{name} {' '.join(map(str, value)) if isinstance(value, list) else value}"
        for name, value in vars(args).items()
    )
    text = table(acting, sampling, command, args.transitions)
    (RESULTS / f"{args.output}.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
