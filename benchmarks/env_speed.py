"""
Throughput of the environments: env steps per second under uniformly random actions.

Usage::

    python benchmarks/env_speed.py                     # every env in ENVS
    python benchmarks/env_speed.py --envs Platforms-v1 --steps 20000
    python benchmarks/env_speed.py --output benchmarks/results/env_speed.md

Each env is made with ``gym.make`` (so the registered TimeLimit and checkers are included, as in training) and
reset whenever an episode ends. Add an env by adding an entry to ``ENVS``.
"""

from __future__ import annotations

import argparse
import pathlib
import platform
import sys
import time
from typing import Any

import gymnasium as gym

import sb3_hits_envs  # noqa: F401  (registers the env ids)

# env id -> keyword arguments for gym.make
ENVS: dict[str, dict[str, Any]] = {
    "Platforms-v1": {},
    "PlatformsTime-v1": {},
    "PlatformsBox2D-v1": {},
    "Drawbridge-v1": {},
    "UR5Reacher-v1": {},
    "PendulumHAC-v1": {},
    "AntFourRooms-v1": {},
    "BallInCup-v1": {},
    "Tennis2D-v1": {},
    "Tennis2DBox2D-v1": {},
    "MomentumGate-v1": {},
}


def measure(env_id: str, n_steps: int = 20_000, seed: int = 0, **make_kwargs: Any) -> float:
    """
    Step an env with random actions and return its throughput.

    :param env_id: registered env id
    :param n_steps: env steps to time
    :param seed: seed of the env and of the actions
    :param make_kwargs: extra arguments for ``gym.make``
    :return: env steps per second (episode resets included)
    """
    env = gym.make(env_id, **make_kwargs)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    # Sample the actions beforehand: their cost is not the env's.
    actions = [env.action_space.sample() for _ in range(n_steps)]
    start = time.perf_counter()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    elapsed = time.perf_counter() - start
    env.close()
    return n_steps / elapsed


def sac_update_seconds(n_updates: int = 200) -> float:
    """Seconds per gradient step of SB3's SAC ([64, 64] nets, batch 256, one thread): the yardstick of an env step."""
    import torch as th
    from stable_baselines3 import SAC

    th.set_num_threads(1)
    model = SAC(
        "MultiInputPolicy",
        "MomentumGate-v1",
        batch_size=256,
        learning_starts=0,
        policy_kwargs={"net_arch": [64, 64]},
        seed=0,
    )
    model.learn(1_000)  # fill the buffer
    start = time.perf_counter()
    model.train(gradient_steps=n_updates, batch_size=256)
    return (time.perf_counter() - start) / n_updates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="*", default=list(ENVS), help="env ids (default: all in ENVS)")
    parser.add_argument("--steps", type=int, default=20_000, help="env steps per env")
    parser.add_argument("--output", type=pathlib.Path, default=None, help="also write the table to this file")
    args = parser.parse_args()
    lines = ["| env | steps/s | µs/step |", "|---|---:|---:|"]
    print("\n".join(lines))
    for env_id in args.envs:
        rate = measure(env_id, args.steps, **ENVS.get(env_id, {}))
        lines.append(f"| {env_id} | {rate:,.0f} | {1e6 / rate:.1f} |")
        print(lines[-1], flush=True)
    update = sac_update_seconds()
    lines += ["", f"One SB3 SAC gradient step ([64, 64], batch 256, one thread): {1e6 * update:,.0f} µs."]
    print(lines[-1])
    if args.output is not None:
        header = [
            "# Environment throughput (random actions, `gym.make`, one process)",
            "",
            f"Command: `python benchmarks/env_speed.py {' '.join(sys.argv[1:])}`",
            f"Machine: {platform.processor() or platform.machine()}, Python {platform.python_version()}.",
            "",
        ]
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text("\n".join([*header, *lines, ""]))


if __name__ == "__main__":
    main()
