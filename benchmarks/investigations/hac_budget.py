"""
Where does HAC's subgoal budget end its deterministic evaluation episodes, and where would its policy go past it?

HAC's higher level has a fixed number of subgoals per episode (Drawbridge-v1: 5, PendulumHAC-v1: 27), and each
hands the lower level a fixed number of actions or ends when it is achieved. Subgoals that are achieved within a
few steps use the budget up early: on Drawbridge while the ship waits at the closed bridge, on the pendulum while it
has not yet swung up. This script runs each run's final checkpoint on the evaluation episodes past the budget: as
the evaluation does (the episode ends with the last subgoal) and on to the time limit, to see whether the policy
would have reached the goal. It also counts each run's evaluations with a success.

    python benchmarks/investigations/hac_budget.py --env Drawbridge-v1 --runs hac-v3-jax_seed0 hac-v3-jax_seed1
    python benchmarks/investigations/hac_budget.py --env PendulumHAC-v1
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

BENCHMARKS = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(BENCHMARKS))
RESULTS = BENCHMARKS / "results"
EVALUATION_SEED = 100_000  # reproduce.evaluate's first episode seed
RIVER_LENGTH = 10.0


def ship_position(observation: dict[str, np.ndarray]) -> float:
    """Drawbridge: the ship's position on the river from its normalised observation (``2·pos/10 − 1``)."""
    return float((observation["observation"][0] + 1.0) * RIVER_LENGTH / 2.0)


def pendulum_angle(observation: dict[str, np.ndarray]) -> float:
    """PendulumHAC: the pole's angle from upright in degrees (0 upright, 180 hanging), from ``[cos θ, sin θ, θ̇]``."""
    cos_angle, sin_angle = observation["observation"][:2]
    return float(abs(np.degrees(np.arctan2(sin_angle, cos_angle))))


@dataclass(frozen=True)
class BudgetEnv:
    """What the report says of one env: the state it shows when the budget ends, and the setting in words."""

    state_label: str
    state_fn: Callable[[dict[str, np.ndarray]], float]
    setting: str
    return_metric: bool  # the env's published figure is the return (-T on failure), else the success rate
    state_format: str = ".0f"


ENVS = {
    "Drawbridge-v1": BudgetEnv(
        "ship position then",
        ship_position,
        "The bridge stands at position 4.3 of 10 and is passable from step 563; the goal is at 8.5.",
        return_metric=True,
        state_format=".2f",
    ),
    "PendulumHAC-v1": BudgetEnv(
        "angle from upright then (°)",
        pendulum_angle,
        "The goal is the pole upright (within 9.5°) at rest (within 0.6 rad/s); episodes start hanging near 180°.",
        return_metric=False,
    ),
}


@dataclass
class Episode:
    """One deterministic episode of a HAC model, run past its subgoal budget."""

    subgoal_lengths: list[int] = field(default_factory=list)  # env steps each top-level subgoal lasted
    budget_end_step: int | None = None  # steps taken when the budget was used up
    state_at_budget_end: float | None = None  # the env's :attr:`BudgetEnv.state_fn` then
    goal_step: int | None = None  # steps to the goal when the budget is ignored

    @property
    def reached_within_budget(self) -> bool:
        """Whether the evaluation, which ends with the budget, counts the episode as a success."""
        return self.goal_step is not None and (self.budget_end_step is None or self.goal_step <= self.budget_end_step)


def run_episode(
    model: object,
    env: object,
    seed: int,
    max_steps: int,
    state_fn: Callable[[dict[str, np.ndarray]], float] = ship_position,
) -> Episode:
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
            episode.state_at_budget_end = state_fn(observation)
        observation, reward, terminated, truncated, info = env.step(action)
        if info.get("is_success", reward == 0):
            episode.goal_step = step + 1
            break
        if terminated or truncated:
            break
    return episode


def successful_evaluations(env_id: str, run: str) -> tuple[int, int]:
    """How many of the run's evaluations had a success, and how many evaluations it has."""
    with (RESULTS / env_id / f"{run}.csv").open() as file:
        rates = [float(row["success_rate"]) for row in csv.DictReader(file)]
    return sum(rate > 0.0 for rate in rates), len(rates)


def evaluated_return(episode: Episode, time_limit: int) -> int:
    """The evaluation's return of the episode: −1 per step before the goal's if reached within the budget, else −T."""
    if episode.reached_within_budget and episode.goal_step is not None:
        return 1 - episode.goal_step
    return -time_limit


def describe(env_id: str, run: str, episodes: list[Episode], time_limit: int) -> str:
    """One table row for a run's final checkpoint."""
    successes, evaluations = successful_evaluations(env_id, run)
    first = episodes[0]
    budget_ends = [episode.budget_end_step for episode in episodes if episode.budget_end_step is not None]
    states = [episode.state_at_budget_end for episode in episodes if episode.state_at_budget_end is not None]
    goal_steps = [episode.goal_step for episode in episodes if episode.goal_step is not None]
    if ENVS[env_id].return_metric:
        final = f"{np.mean([evaluated_return(episode, time_limit) for episode in episodes]):.0f}"
    else:
        final = f"{np.mean([episode.reached_within_budget for episode in episodes]):.2f}"
    return (
        f"| {run} | {successes} of {evaluations} | {final} | "
        f"{', '.join(str(length) for length in first.subgoal_lengths[:6])} | "
        f"{_range(budget_ends)} | {_range(states, ENVS[env_id].state_format)} | "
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
    parser.add_argument("--env", default="Drawbridge-v1", choices=list(ENVS))
    parser.add_argument("--runs", nargs="+", default=[f"hac-v3-jax_seed{seed}" for seed in range(3)])
    parser.add_argument("--episodes", type=int, help="evaluation episodes (default: the runs' own, 5 or 10)")
    parser.add_argument("--output", help="default: benchmarks/results/<env>/budget_hac.md")
    args = parser.parse_args()
    import gymnasium as gym
    import torch
    from reproduce import checkpoint_files, run_record

    import sb3_hits_envs  # noqa: F401
    from sb3_hits.zoo.enjoy import load_model

    torch.set_num_threads(1)
    env_id, described = args.env, ENVS[args.env]
    n_episodes = args.episodes or int(run_record(env_id, args.runs[0]).get("eval_episodes", 5))
    metric = "evaluated return" if described.return_metric else "evaluated success"
    lines = [
        f"# {env_id}: where HAC's subgoal budget ends its evaluation episodes",
        "",
        f"Each run's final checkpoint on its {n_episodes} evaluation episodes (deterministic, seeds from",
        f"{EVALUATION_SEED}), run past the subgoal budget to the time limit to see where the policy would go.",
        described.setting,
        f"`python benchmarks/investigations/hac_budget.py --env {env_id} --runs {' '.join(args.runs)}`",
        "",
        f"| run | evaluations with a success | final: {metric} | steps per subgoal (first episode) "
        f"| budget used up at step | {described.state_label} | steps to the goal past the budget |",
        "|---|---|---|---|---|---|---|",
    ]
    for run in args.runs:
        env = gym.make(env_id)
        assert env.spec is not None and env.spec.max_episode_steps is not None
        model = load_model("hac", checkpoint_files(RESULTS / env_id / "checkpoints" / run) / "model.zip", env)
        time_limit = env.spec.max_episode_steps
        episodes = [
            run_episode(model, env, EVALUATION_SEED + index, time_limit, described.state_fn)
            for index in range(n_episodes)
        ]
        lines.append(describe(env_id, run, episodes, time_limit))
        env.close()
    output = Path(args.output) if args.output else RESULTS / env_id / "budget_hac.md"
    output.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
