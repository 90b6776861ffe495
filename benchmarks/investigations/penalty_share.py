"""
Share of testing penalties in the higher level's replay batches, drawn as SB3 draws (``transition``) and as stored
hindsight copies (``copies``), on every env with a trained HiTS run.

    python benchmarks/investigations/penalty_share.py --steps 30000

Each env's committed HiTS checkpoint acts (without training, its lower level stochastic while a subgoal is tested)
for ``--steps`` env steps into empty buffers; the higher level's batches are then drawn both ways. Writes
``benchmarks/results/penalty_share.md``.
"""

from __future__ import annotations

import argparse
import pathlib

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results"
# {env: HiTS run whose checkpoint acts}
RUNS = {
    "MomentumGate-v1": "hits_seed0",
    "Drawbridge-v1": "hits_seed0",
    "PendulumHAC-v1": "hits_seed0",
    "UR5Reacher-v1": "hits_seed0",
    "Platforms-v1": "hits-copies_seed0",
    "Tennis2D-v1": "hits-released_seed0",
}


def batch_shares(env_id: str, run: str, steps: int, n_samples: int, seed: int) -> dict[str, float]:
    """
    Collect ``steps`` env steps with a trained run and split its higher level's batches both ways.

    :param env_id: the env
    :param run: the run's checkpoint folder name
    :param steps: env steps to collect
    :param n_samples: batch entries drawn per way
    :param seed: seed of the collection and the draws
    :return: penalty shares of the stored transitions and of both draws, and the testing-penalty rate
    """
    import gymnasium as gym
    import torch as th

    import sb3_hits_envs  # noqa: F401
    from sb3_hits import HiTS
    from sb3_hits.buffers import HindsightSampling

    th.set_num_threads(1)
    path = RESULTS / env_id / "checkpoints" / run / "model.zip"
    model = HiTS.load(path, env=gym.make(env_id), seed=seed)
    model.deterministic_testing = False
    for level in model.hierarchy_levels:
        level.gradient_steps = 0.0  # act only
    model.learn(steps, log_interval=0)
    buffer = model.high.replay_buffer
    stored = buffer.n_sampleable
    shares = {"stored": float(np.mean(~buffer.hindsight[:stored, 0]))}
    np.random.seed(seed)  # noqa: NPY002 (the buffer draws from NumPy's global generator)
    for sampling in (HindsightSampling.TRANSITION, HindsightSampling.COPIES):
        buffer.hindsight_sampling = sampling
        positions = buffer.draw_positions(n_samples)
        shares[sampling.value] = float(np.mean(~buffer.hindsight[positions, 0]))
    shares["testing_penalty_rate"] = float(np.mean(model._rollout.stats.testing_missed or [np.nan]))
    return shares


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=30_000)
    parser.add_argument("--samples", type=int, default=200_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--envs", nargs="+", default=list(RUNS))
    args = parser.parse_args()
    lines = [
        "# Testing penalties in the higher level's batches",
        "",
        f"Each env's HiTS checkpoint acted for {args.steps:,} env steps without training (the lower level stochastic",
        "while a subgoal is tested); the higher level's batches drawn both ways "
        f"({args.samples:,} entries each): `python benchmarks/investigations/penalty_share.py --steps {args.steps}`.",
        "",
        "| env | run | missed tested subgoals | penalties among stored transitions | in batches, transition draw "
        "| in batches, copies draw |",
        "|---|---|---|---|---|---|",
    ]
    for env_id in args.envs:
        shares = batch_shares(env_id, RUNS[env_id], args.steps, args.samples, args.seed)
        print(env_id, shares, flush=True)
        lines.append(
            f"| {env_id} | {RUNS[env_id]} | {shares['testing_penalty_rate']:.2f} | {shares['stored']:.3f} "
            f"| {shares['transition']:.3f} | {shares['copies']:.3f} |"
        )
    path = RESULTS / "penalty_share.md"
    path.write_text("\n".join(lines) + "\n")
    print(path.read_text())


if __name__ == "__main__":
    main()
