"""
Draw the README's figure of timed subgoals: one deterministic episode of a committed HiTS model on Platforms-v1.

    python docs/timed_subgoals_figure.py [--run hits-copies_seed0] [--seed 0] [--output docs/_static/timed_subgoals.png]

Left: the ball's path in the scene and each timed subgoal's position, labelled with the step it is due at. Right:
the ball's and the platforms' heights over the episode, each subgoal drawn at its due step.
"""

from __future__ import annotations

import argparse
import pathlib

import gymnasium as gym
import matplotlib
import numpy as np
import torch as th

import sb3_hits_envs  # noqa: F401  (registers the environments)
from sb3_hits import HiTS

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.patches import Rectangle

ROOT = pathlib.Path(__file__).resolve().parent.parent
CHECKPOINTS = ROOT / "benchmarks" / "results" / "Platforms-v1" / "checkpoints"
# The scene's static boxes as (x, y) of the lower left corner, width, height (docs/guide/envs/platforms.md).
SCENE = (((-1.0, -1.3), 1.5, 0.7), ((0.5, -1.3), 0.5, 0.3), ((-1.0, 0.3), 1.0, 0.1))
TRIGGER = ((-0.05, -0.6), 0.1, 0.1)


def run_episode(model: HiTS, seed: int) -> tuple[np.ndarray, list[tuple[int, float, np.ndarray]], np.ndarray]:
    """
    One deterministic episode.

    :param model: the trained HiTS model
    :param seed: the env's reset seed
    :return: the observations after each step, the timed subgoals as (emitted at, due at, subgoal), the goal
    """
    env = gym.make("Platforms-v1")
    observation, _ = env.reset(seed=seed)
    state, observations, subgoals = None, [observation["observation"]], []
    for step in range(env.spec.max_episode_steps):
        action, new_state = model.predict(observation, state=state, deterministic=True)
        if state is None or new_state[2][0] != state[2][0]:  # a new timed subgoal: due time_left + 1 steps later
            subgoals.append((step, step + float(new_state[1][0]) + 1.0, np.array(new_state[0][0])))
        state = new_state
        observation, _, terminated, truncated, _ = env.step(action)
        observations.append(observation["observation"])
        if terminated or truncated:
            break
    return np.array(observations), subgoals, observation["desired_goal"]


def draw(observations: np.ndarray, subgoals: list, goal: np.ndarray, output: pathlib.Path) -> None:
    """
    Draw the episode into a PNG.

    :param observations: the observations of the episode, one row per step
    :param subgoals: (emitted at, due at, subgoal) per timed subgoal
    :param goal: the episode's goal
    :param output: the PNG file
    """
    figure, (scene, timeline) = plt.subplots(1, 2, figsize=(10, 3.6), gridspec_kw={"width_ratios": [1, 1.5]})
    for corner, width, height in SCENE:
        scene.add_patch(Rectangle(corner, width, height, color="0.75"))
    scene.add_patch(Rectangle(*TRIGGER, color="gold", alpha=0.6))
    steps = np.arange(len(observations))
    scene.scatter(observations[:, 0], observations[:, 1], c=steps, cmap="viridis", s=3, label="ball")
    scene.plot(*goal, marker="*", color="black", markersize=12, linestyle="none", label="goal")
    for number, (_, due, subgoal) in enumerate(subgoals):
        scene.plot(subgoal[0], subgoal[1], "o", markerfacecolor="none", markeredgecolor="tab:red", markersize=9)
        scene.annotate(f"{number + 1}: t={due:.0f}", subgoal[:2], textcoords="offset points", xytext=(5, 5), fontsize=7)
    scene.set(xlim=(-1.0, 1.0), ylim=(-1.05, 0.6), aspect="equal", title="where: the ball's path and the subgoals")
    scene.legend(loc="lower left", fontsize=7)

    timeline.plot(steps, observations[:, 1], color="tab:blue", label="ball y")
    timeline.plot(steps, observations[:, 6], color="0.5", linestyle="--", label="elevator y")
    timeline.plot(steps, observations[:, 10], color="0.5", linestyle=":", label="platform1 y")
    for emitted, due, subgoal in subgoals:
        timeline.axvline(emitted, color="tab:red", alpha=0.15)
        timeline.plot(due, subgoal[1], "o", markerfacecolor="none", markeredgecolor="tab:red", markersize=8)
    timeline.plot([], [], "o", markerfacecolor="none", markeredgecolor="tab:red", label="subgoal y at its due step")
    timeline.set(xlabel="env step", ylabel="y (m)", title="when: each timed subgoal at the step it is due")
    timeline.legend(loc="upper left", fontsize=7)
    figure.suptitle(f"HiTS on Platforms-v1: {len(subgoals)} timed subgoals, goal reached at step {len(steps) - 1}")
    figure.tight_layout()
    output.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(output, dpi=100)
    plt.close(figure)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--run", default="hits-copies_seed0", help="a run under benchmarks/results/Platforms-v1/")
    parser.add_argument("--seed", type=int, default=0, help="the episode's reset seed")
    parser.add_argument("--output", type=pathlib.Path, default=ROOT / "docs" / "_static" / "timed_subgoals.png")
    args = parser.parse_args()
    th.set_num_threads(1)
    model = HiTS.load(CHECKPOINTS / args.run / "model.zip", env=gym.make("Platforms-v1"), device="cpu")
    observations, subgoals, goal = run_episode(model, args.seed)
    draw(observations, subgoals, goal, args.output)
    print(f"{len(subgoals)} timed subgoals over {len(observations) - 1} steps: {args.output}")


if __name__ == "__main__":
    main()
