"""
Why do HAC's deterministic evaluations on Drawbridge-v1 flip between a success near −870 and −1000?

HAC's higher level has 5 subgoals (the released configuration), and each hands the lower level up to 200 actions
or until it is achieved. An episode that reaches the goal needs its 5 subgoals to last past step 563, where the
bridge becomes passable. This script runs each run's final checkpoint on the evaluation episodes twice: as the
evaluation does (the episode ends when the 5th subgoal ends), and past the budget to see where the policy would
have gone. It also counts each run's evaluations with a success.

    python benchmarks/investigations/drawbridge_hac_budget.py --runs hac-v3-jax_seed0 hac-v3-jax_seed1
"""

from __future__ import annotations

import argparse
import csv
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

BENCHMARKS = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(BENCHMARKS))
RESULTS = BENCHMARKS / "results" / "Drawbridge-v1"
BRIDGE_PASSABLE_STEP = 563
EVALUATION_SEED = 100_000  # reproduce.evaluate's first episode seed
RIVER_LENGTH = 10.0


@dataclass
class Episode:
    """One deterministic episode of a HAC model, run past its subgoal budget."""

    subgoal_lengths: list[int] = field(default_factory=list)  # env steps each top-level subgoal lasted
    budget_end_step: int | None = None  # steps taken when the budget was used up
    position_at_budget_end: float | None = None  # ship position on the river (0 to 10)
    goal_step: int | None = None  # steps to the goal when the budget is ignored


def run_episode(model: object, env: object, seed: int, max_steps: int) -> Episode:
    """Run one episode with ``model.predict`` past the budget (the evaluation stops at :attr:`budget_end_step`)."""
    observation, _ = env.reset(seed=seed)
    episode, state, subgoal_start, completed = Episode(), None, 0, 0
    for step in range(max_steps):
        action, state = model.predict(observation, state=state, deterministic=True)
        counts = state[1][0]
        if counts[1] > completed:  # the top level's subgoal ended before this step
            episode.subgoal_lengths.append(step - subgoal_start)
            subgoal_start, completed = step, int(counts[1])
        if episode.budget_end_step is None and model.budget_exhausted(state)[0]:
            episode.budget_end_step = step
            episode.position_at_budget_end = ship_position(observation)
        observation, reward, terminated, truncated, info = env.step(action)
        if info.get("is_success", reward == 0):
            episode.goal_step = step + 1
            break
        if terminated or truncated:
            break
    return episode


def ship_position(observation: dict[str, np.ndarray]) -> float:
    """The ship's position on the river from its normalised observation (``2·pos/10 − 1``)."""
    return float((observation["observation"][0] + 1.0) * RIVER_LENGTH / 2.0)


def successful_evaluations(run: str) -> tuple[int, int]:
    """How many of the run's evaluations had a success, and how many evaluations it has."""
    with (RESULTS / f"{run}.csv").open() as file:
        rates = [float(row["success_rate"]) for row in csv.DictReader(file)]
    return sum(rate > 0.0 for rate in rates), len(rates)


def evaluated_return(episode: Episode, time_limit: int) -> int:
    """The evaluation's return of the episode: −1 per step before the goal's if reached within the budget, else −T."""
    reached = episode.goal_step is not None and (
        episode.budget_end_step is None or episode.goal_step <= episode.budget_end_step
    )
    return 1 - episode.goal_step if reached and episode.goal_step is not None else -time_limit


def describe(run: str, episodes: list[Episode], time_limit: int) -> str:
    """One table row for a run's final checkpoint."""
    successes, evaluations = successful_evaluations(run)
    first = episodes[0]
    budget_ends = [episode.budget_end_step for episode in episodes if episode.budget_end_step is not None]
    positions = [episode.position_at_budget_end for episode in episodes if episode.position_at_budget_end is not None]
    goal_steps = [episode.goal_step for episode in episodes if episode.goal_step is not None]
    returns = [evaluated_return(episode, time_limit) for episode in episodes]
    return (
        f"| {run} | {successes} of {evaluations} | {np.mean(returns):.0f} | "
        f"{', '.join(str(length) for length in first.subgoal_lengths[:6])} | "
        f"{_range(budget_ends)} | {_range(positions, '.2f')} | "
        f"{_range(goal_steps) if goal_steps else 'never'} ({len(goal_steps)} of {len(episodes)}) |"
    )


def _range(values: list[float] | list[int], spec: str = ".0f") -> str:
    """``a`` or ``a–b`` over the values, ``–`` without any."""
    if not values:
        return "–"
    low, high = min(values), max(values)
    return f"{low:{spec}}" if low == high else f"{low:{spec}}–{high:{spec}}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", nargs="+", default=[f"hac-v3-jax_seed{seed}" for seed in range(3)])
    parser.add_argument("--episodes", type=int, default=5, help="evaluation episodes (the runs' own: 5)")
    parser.add_argument("--output", default=str(RESULTS / "budget_hac.md"))
    args = parser.parse_args()
    import gymnasium as gym
    import torch
    from reproduce import checkpoint_files

    import sb3_hits_envs  # noqa: F401
    from sb3_hits.zoo.enjoy import load_model

    torch.set_num_threads(1)
    lines = [
        "# Drawbridge-v1: where HAC's subgoal budget ends its evaluation episodes",
        "",
        f"Each run's final checkpoint on its {args.episodes} evaluation episodes (deterministic, seeds from",
        f"{EVALUATION_SEED}), run past the budget of 5 subgoals to see where the policy would go. The bridge stands at",
        f"position 4.3 of 10 and is passable from step {BRIDGE_PASSABLE_STEP}; the goal is at 8.5.",
        f"`python benchmarks/investigations/drawbridge_hac_budget.py --runs {' '.join(args.runs)}`",
        "",
        "| run | evaluations with a success | final: evaluated return | steps per subgoal (first episode) "
        "| budget used up at step | ship position then | steps to the goal past the budget |",
        "|---|---|---|---|---|---|---|",
    ]
    for run in args.runs:
        env = gym.make("Drawbridge-v1")
        assert env.spec is not None and env.spec.max_episode_steps is not None
        model = load_model("hac", checkpoint_files(RESULTS / "checkpoints" / run) / "model.zip", env)
        time_limit = env.spec.max_episode_steps
        episodes = [run_episode(model, env, EVALUATION_SEED + index, time_limit) for index in range(args.episodes)]
        lines.append(describe(run, episodes, time_limit))
        env.close()
    Path(args.output).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
