"""Quick start: train HiTS on MomentumGate-v1 for a few minutes, print its success rate and save a plot.

    python examples/quickstart.py [--steps 24000] [--output quickstart_output]

MomentumGate-v1 is a timing task: a cart that cannot brake must pass a gate during the 10 steps it is open,
so it has to wait, then accelerate. The script evaluates the deterministic hierarchy every 2,000 steps with
SB3's EvalCallback and writes ``learning_curve.png`` and the trained model to the output folder.
"""

from __future__ import annotations

import argparse
import pathlib
import time

import gymnasium as gym
import matplotlib
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.monitor import Monitor

import sb3_hits_envs  # noqa: F401  (registers the environments)
from sb3_hits import HiTS
from sb3_hits_envs.momentum_gate import HITS_KWARGS

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=24_000, help="env steps to train")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output", type=pathlib.Path, default=pathlib.Path("quickstart_output"))
    args = parser.parse_args()
    th.set_num_threads(1)  # small networks: one thread is fastest on CPU
    args.output.mkdir(parents=True, exist_ok=True)

    model = HiTS("MultiInputPolicy", "MomentumGate-v1", seed=args.seed, **HITS_KWARGS)
    eval_callback = EvalCallback(
        Monitor(gym.make("MomentumGate-v1")),
        n_eval_episodes=20,
        eval_freq=2_000,
        log_path=str(args.output),
        verbose=0,
    )
    start = time.time()
    model.learn(args.steps, callback=eval_callback, progress_bar=True)
    minutes = (time.time() - start) / 60
    model.save(args.output / "hits_momentum_gate")

    evaluations = np.load(args.output / "evaluations.npz")
    steps, success = evaluations["timesteps"], evaluations["successes"].mean(axis=1)
    for step, rate in zip(steps, success):
        print(f"step {step:>6d}: success rate {rate:.2f}")
    figure, axis = plt.subplots(figsize=(6, 3.5))
    axis.plot(steps, success, marker="o")
    axis.set(
        xlabel="env steps", ylabel="success rate (deterministic)", ylim=(-0.05, 1.05), title="HiTS on MomentumGate-v1"
    )
    axis.grid(alpha=0.3)
    figure.tight_layout()
    figure.savefig(args.output / "learning_curve.png", dpi=120)
    print(
        f"HiTS on MomentumGate-v1: final success rate {success[-1]:.2f} (best {success.max():.2f}) after "
        f"{args.steps} steps in {minutes:.1f} min. Plot: {args.output / 'learning_curve.png'}"
    )


if __name__ == "__main__":
    main()
