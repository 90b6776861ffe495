"""
Why does a trained HiTS run on UR5Reacher-v1 miss some goals? Success against the goal's pan angle, and the lower
level's subgoal misses near the pan's ±π seam.

The env's goal test wraps angle differences (a pan of 3.1 is 0.08 from -3.1), while a ``SubgoalSpec`` compares
subgoal and achieved subgoal with a plain L2 distance on the wrapped angles. A timed subgoal just on one side of
the seam is then "missed" when the arm stops just across it. This script evaluates a committed checkpoint on goals
whose pan spans the task's range and reports, per bin of ``|pan|``, the success rate and the share of timed
subgoals that came due missed with a wrapped error below the threshold (missed only because of the seam).

    python benchmarks/investigations/ur5_seam.py --run hits_seed1 --episodes 60
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

BENCHMARKS = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(BENCHMARKS))
RESULTS = BENCHMARKS / "results" / "UR5Reacher-v1"
BIN_EDGES = np.array([np.pi / 4, np.pi / 2, 3 * np.pi / 4, 0.9 * np.pi, np.pi + 1e-9])


def feasible_goals(n: int, seed: int) -> np.ndarray:
    """``n`` goals of the task with pans spread evenly over ``π/4 < |pan| ≤ π`` (both signs)."""
    from sb3_hits_envs.mujoco.ur5 import GOAL_HIGH, GOAL_LOW, ur5_goal_is_feasible

    rng = np.random.default_rng(seed)
    goals = []
    pans = np.linspace(np.pi / 4 + 0.01, np.pi, n) * np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    for pan in pans:
        while True:
            goal = np.array([pan, *rng.uniform(GOAL_LOW[1:], GOAL_HIGH[1:])])
            if ur5_goal_is_feasible(goal):
                goals.append(goal)
                break
    return np.array(goals)


def run_episode(model, env, goal: np.ndarray, seed: int) -> tuple[bool, int, int, int, float, float]:
    """
    Success, timed subgoals due, missed, missed only across the seam (wrapped error below the thresholds), the
    largest |pan| among the episode's subgoals and the smallest wrapped pan error the arm reached.
    """
    from sb3_hits_envs.mujoco.mujoco_env import wrap_angle

    spec = model.subgoal_spec
    observation, _ = env.reset(seed=seed, options={"goal": goal})
    state, due, missed, seam_only, success = None, 0, 0, 0, False
    largest_pan, closest_pan = 0.0, np.inf
    while True:
        action, state = model.predict(observation, state=state, deterministic=True)
        largest_pan = max(largest_pan, abs(float(state[0][0][0])))
        if model.budget_exhausted(state)[0]:
            return success, due, missed, seam_only, largest_pan, closest_pan
        observation, reward, terminated, truncated, info = env.step(action)
        success |= bool(info.get("is_success", reward == 0))
        pan_error = abs(float(wrap_angle(observation["achieved_goal"][0] - goal[0])))
        closest_pan = min(closest_pan, pan_error)
        if float(state[1][0]) <= 0.0:
            due += 1
            achieved = spec.achieved_subgoal(np.asarray(observation["observation"]))
            subgoal = state[0][0]
            if not spec.is_achieved(achieved, subgoal):
                missed += 1
                wrapped = achieved.copy()
                wrapped[:3] = subgoal[:3] + wrap_angle(achieved[:3] - subgoal[:3])
                seam_only += bool(spec.is_achieved(wrapped, subgoal))
        if terminated or truncated:
            return success, due, missed, seam_only, largest_pan, closest_pan


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--run", default="hits_seed1", help="a run with a checkpoint under UR5Reacher-v1/checkpoints")
    parser.add_argument("--episodes", type=int, default=60)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    import gymnasium as gym
    import torch
    from reproduce import checkpoint_files

    import sb3_hits_envs  # noqa: F401
    from sb3_hits import HiTS

    torch.set_num_threads(1)
    env = gym.make("UR5Reacher-v1")
    model = HiTS.load(checkpoint_files(RESULTS / "checkpoints" / args.run) / "model.zip", env=env)
    goals = feasible_goals(args.episodes, args.seed)
    rows = [run_episode(model, env, goal, 10_000 + index) for index, goal in enumerate(goals)]
    bins = np.digitize(np.abs(goals[:, 0]), BIN_EDGES) - 1
    lines = [
        f"# UR5Reacher-v1: where `{args.run}` misses goals",
        "",
        f"{args.episodes} deterministic episodes on goals whose pan spans π/4 < |pan| ≤ π (both signs, the other two",
        'angles drawn as the env draws them). "Seam-only misses": timed subgoals that came due and were missed,',
        "although the wrapped angle error is within the thresholds (the arm stopped just across ±π).",
        "",
        "| |pan| | episodes | success | subgoals due | missed | seam-only misses | largest subgoal |pan| (mean) "
        "| closest pan error (mean) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for index in range(len(BIN_EDGES) - 1):
        chosen = [row for row, b in zip(rows, bins) if b == index]
        if not chosen:
            continue
        success = np.mean([row[0] for row in chosen])
        due, missed, seam = (sum(row[k] for row in chosen) for k in (1, 2, 3))
        lines.append(
            f"| {BIN_EDGES[index]:.2f}–{min(BIN_EDGES[index + 1], np.pi):.2f} | {len(chosen)} | {success:.2f} | "
            f"{due} | {missed} | {seam} | {np.mean([row[4] for row in chosen]):.2f} | "
            f"{np.mean([row[5] for row in chosen]):.2f} |"
        )
    lines += ["", "Produced by:", "", f"    python benchmarks/investigations/ur5_seam.py --run {args.run} "
              f"--episodes {args.episodes} --seed {args.seed}", ""]  # fmt: skip
    text = "\n".join(lines)
    (RESULTS / f"seam_{args.run}.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
