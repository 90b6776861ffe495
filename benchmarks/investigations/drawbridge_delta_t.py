"""
Why does a HiTS run on Drawbridge-v1 never succeed while other seeds do? Its Δt over training, and what its final
policy does (``sb3_hits.diagnose``).

Drawbridge's bridge is passable from step 563 on, and the configuration gives the higher level 5 subgoals with
Δt ≤ 200 and a cost w·Δt/Δt_max per subgoal (w = 2.2555). A higher level that has not yet seen the goal reached
pays least with short subgoals; 5 short subgoals then end the episode before the bridge opens, so no rollout (and
no hindsight goal past the bridge) can show it otherwise. This script reads each run's evaluations (the mean Δt
of its evaluation episodes) and diagnoses its committed final checkpoint.

    python benchmarks/investigations/drawbridge_delta_t.py --runs hits-jax_seed0 hits-jax_seed1 hits-jax_seed2
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(BENCHMARKS))
RESULTS = BENCHMARKS / "results" / "Drawbridge-v1"
BRIDGE_PASSABLE_STEP = 563
TRACKED_STEPS = (10_000, 50_000, 100_000, 200_000, 300_000, 500_000)


def evaluations(run: str) -> list[dict[str, float]]:
    """The run's evaluation rows (steps, success rate, mean return, mean Δt of the evaluation episodes)."""
    with (RESULTS / f"{run}.csv").open() as file:
        return [{key: float(value) for key, value in row.items() if value != ""} for row in csv.DictReader(file)]


def delta_t_at(rows: list[dict[str, float]], steps: int) -> str:
    """Mean Δt of the evaluation at ``steps`` (``–`` if the run has none there)."""
    for row in rows:
        if int(row["steps"]) == steps and "mean_delta_t" in row:
            return f"{row['mean_delta_t']:.0f}"
    return "–"


def first_success(rows: list[dict[str, float]]) -> str:
    """Env steps of the first evaluation with a success."""
    for row in rows:
        if row["success_rate"] > 0.0:
            return f"{int(row['steps']):,}"
    return "never"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", nargs="+", default=["hits-jax_seed0", "hits-jax_seed1", "hits-jax_seed2"])
    parser.add_argument("--episodes", type=int, default=10)
    args = parser.parse_args()
    import gymnasium as gym
    import torch
    from reproduce import checkpoint_files

    import sb3_hits_envs  # noqa: F401
    from sb3_hits import HiTS, diagnose

    torch.set_num_threads(1)
    lines = [
        "# Drawbridge-v1: Δt of runs that succeed and runs that never do",
        "",
        "Mean Δt of each run's deterministic evaluation episodes during training, then its final checkpoint",
        f"diagnosed on {args.episodes} deterministic episodes (`sb3_hits.diagnose`). The bridge is passable from step",
        f"{BRIDGE_PASSABLE_STEP}; the higher level has 5 subgoals of Δt ≤ 200, so a plan that reaches the goal needs",
        f"5 × mean Δt > {BRIDGE_PASSABLE_STEP}, a mean Δt above {BRIDGE_PASSABLE_STEP / 5:.0f}.",
        "",
        "| run | first success | " + " | ".join(f"Δt at {steps:,}" for steps in TRACKED_STEPS) + " | final: success "
        "| mean Δt | steps the 5 subgoals cover | episodes ended by the budget | critic at the start | never-reached "
        "return |",
        "|---|---|" + "---|" * len(TRACKED_STEPS) + "---|---|---|---|---|---|",
    ]
    for run in args.runs:
        rows = evaluations(run)
        env = gym.make("Drawbridge-v1")
        model = HiTS.load(checkpoint_files(RESULTS / "checkpoints" / run) / "model.zip", env=env)
        diagnosis = diagnose(model, env, n_episodes=args.episodes)
        assert diagnosis.subgoal_budget is not None, "Drawbridge's configuration has a subgoal budget"
        tracked = " | ".join(delta_t_at(rows, steps) for steps in TRACKED_STEPS)
        lines.append(
            f"| {run} | {first_success(rows)} | {tracked} | {diagnosis.success_rate:.2f} | "
            f"{diagnosis.mean_delta_t:.1f} | {diagnosis.subgoal_budget * diagnosis.mean_delta_t:.0f} | "
            f"{diagnosis.budget_ended:.2f} | {diagnosis.high_initial_q:.1f} | {diagnosis.high_q_floor:.1f} |"
        )
    lines += [
        "",
        "Produced by:",
        "",
        f"    python benchmarks/investigations/drawbridge_delta_t.py --runs {' '.join(args.runs)} "
        f"--episodes {args.episodes}",
        "",
    ]
    text = "\n".join(lines)
    (RESULTS / "delta_t_hits.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
