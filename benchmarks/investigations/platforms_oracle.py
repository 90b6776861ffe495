"""
Give a trained HiTS lower level on Platforms-v1 the timed subgoals of a known solution.

Whether a hierarchy that fails Platforms fails at the lower level (it cannot carry out the manoeuvres) or at the
higher level (it does not ask for them) shows when the higher level is replaced by an oracle: the scripted
controller of ``sb3_hits_envs.platforms.scripted`` solves the task, and its trajectory, cut at the end of each of its
stages (and wherever a stage is longer than ``--max-gap`` steps), gives timed subgoals ``(position, velocity, Δt)``. The
trained lower level then runs on its own, deterministic, one subgoal after the other. If it has not reached the goal
when the script has, it gets the last subgoal once more with Δt_max. Script and lower level run in the env the run
was trained with (its ``--env-kwarg``, in the run's JSON).

    python benchmarks/investigations/platforms_oracle.py --run hits_seed0

prints, per env seed, whether the lower level solved the task and how far it was from each subgoal when due, and
writes ``benchmarks/results/Platforms-v1/oracle_<run>.md``.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))  # benchmarks/, for reproduce

import reproduce

if TYPE_CHECKING:
    from sb3_hits import HiTS

RESULTS = reproduce.RESULTS / "Platforms-v1"


@dataclass
class Reference:
    """The scripted controller's episode: subgoal-space states per step and the stage it was in."""

    states: np.ndarray  # (steps, 4): position and velocity after each step
    stages: list[str]


@dataclass
class OracleEpisode:
    """How the lower level fared: solved or not, at which step, and how close it came to each subgoal."""

    success: bool
    steps: int
    # Per subgoal not solving the task: the step it ended (due, or the retry's end), the script's stage at its
    # reference step, position and velocity errors then.
    subgoals: list[tuple[int, str, float, float]]


def scripted_reference(seed: int, env_kwargs: dict[str, Any] | None = None) -> Reference:
    """
    Run the scripted controller for one episode of Platforms-v1.

    :param seed: the env seed
    :param env_kwargs: keyword arguments of the env's constructor (a run's ``--env-kwarg``)
    """
    import gymnasium as gym

    from sb3_hits_envs.platforms.scripted import ScriptedController

    env = gym.make("Platforms-v1", **(env_kwargs or {}))
    observation, _ = env.reset(seed=seed)
    controller = ScriptedController()
    states, stages = [], []
    while True:
        observation, _, terminated, truncated, _ = env.step(controller(observation))
        states.append(observation["observation"][:4].copy())
        stages.append(controller.state)
        if terminated or truncated:
            break
    if not terminated:
        raise RuntimeError(f"The scripted controller did not solve Platforms-v1 with seed {seed}.")
    return Reference(np.array(states), stages)


def waypoint_steps(stages: list[str], max_gap: int) -> list[int]:
    """
    Steps (0-based) whose states become subgoals: the last step of each stage and of the episode, with steps
    added so that no two consecutive subgoals are more than ``max_gap`` steps apart.

    :param stages: the script's stage at each step
    :param max_gap: the longest Δt to ask for (at most the hierarchy's Δt_max)
    :return: increasing steps, the last one the episode's last step
    """
    if max_gap < 1:
        raise ValueError(f"max_gap must be at least 1 step, got {max_gap}.")
    ends = [step for step in range(len(stages) - 1) if stages[step + 1] != stages[step]] + [len(stages) - 1]
    steps: list[int] = []
    previous = -1
    for end in ends:
        pieces = -(-(end - previous) // max_gap)  # ceil: equal pieces of at most max_gap steps
        steps += [previous + round((end - previous) * k / pieces) for k in range(1, pieces + 1)]
        previous = end
    return steps


def check_waypoints(steps: list[int], reference_length: int, delta_t_max: float) -> None:
    """
    Waypoints must be steps of the reference, increasing, at most Δt_max apart.

    :param steps: the waypoints (0-based steps of the reference)
    :param reference_length: the reference episode's number of steps
    :param delta_t_max: the hierarchy's Δt_max
    """
    if not steps or steps[0] < 0 or steps[-1] >= reference_length:
        raise ValueError(f"Waypoints {steps} must be steps of the scripted episode, 0 to {reference_length - 1}.")
    gaps = [later - earlier for earlier, later in zip([-1, *steps[:-1]], steps)]
    if min(gaps) < 1:
        raise ValueError(f"Waypoints {steps} must increase.")
    if max(gaps) > delta_t_max:
        raise ValueError(f"Waypoints {steps} ask for a Δt of {max(gaps)}, above the run's Δt_max of {delta_t_max:g}.")


def run_oracle(
    model: HiTS, reference: Reference, seed: int, steps: list[int], env_kwargs: dict[str, Any] | None = None
) -> OracleEpisode:
    """
    Run the trained lower level on the reference's timed subgoals (deterministic).

    :param model: a trained HiTS model of Platforms-v1
    :param reference: the scripted episode of the same env seed
    :param seed: the env seed
    :param steps: steps of the reference whose states are the subgoals, each due right after its step
    :param env_kwargs: keyword arguments of the env's constructor (the reference's)
    :return: the episode's outcome
    """
    import gymnasium as gym

    env = gym.make("Platforms-v1", **(env_kwargs or {}))
    observation, _ = env.reset(seed=seed)
    assert model.delta_t_max is not None
    delta_t_max = float(model.delta_t_max)
    check_waypoints(steps, len(reference.stages), delta_t_max)
    schedule = [
        (reference_step, reference_step - previous) for previous, reference_step in zip([-1, *steps[:-1]], steps)
    ]
    schedule.append((steps[-1], round(delta_t_max)))  # a second try at the last subgoal
    step, subgoals = 0, list[tuple[int, str, float, float]]()
    for reference_step, delta_t in schedule:
        subgoal = reference.states[reference_step][None].astype(np.float32)
        state = (subgoal, np.array([float(delta_t)]), np.array([1]))
        for _ in range(delta_t):
            action, state = model.predict(observation, state, deterministic=True)
            observation, _, terminated, truncated, _ = env.step(action)
            step += 1
            if terminated:
                return OracleEpisode(True, step, subgoals)
            if truncated:
                return OracleEpisode(False, step, subgoals)
        error = observation["observation"][:4] - reference.states[reference_step]
        position_error, velocity_error = float(np.linalg.norm(error[:2])), float(np.linalg.norm(error[2:]))
        subgoals.append((step, reference.stages[reference_step], position_error, velocity_error))
    return OracleEpisode(False, step, subgoals)


def report(run: str, command: str, episodes: dict[int, OracleEpisode], script_steps: dict[int, int]) -> str:
    """Markdown: one line per env seed, then the first seed's subgoals."""
    lines = [
        f"# Platforms-v1: the lower level of `{run}` on the scripted controller's timed subgoals",
        "",
        f"Produced by `{command}` (see the script's docstring).",
        "",
        "| env seed | script solves at step | lower level solves | at step | subgoals given |",
        "|---|---|---|---|---|",
    ]
    for seed, episode in episodes.items():
        lines.append(
            f"| {seed} | {script_steps[seed]} | {'yes' if episode.success else 'no'} | {episode.steps} | "
            f"{len(episode.subgoals) + int(episode.success)} |"
        )
    first = next(iter(episodes))
    lines += [
        "",
        f"Env seed {first}, each subgoal when it ended (the last one is the retry; the solving one is not listed):",
        "",
        "| ended at step | script's stage | position error | velocity error |",
        "|---|---|---|---|",
    ]
    lines += [
        f"| {due} | {stage} | {position:.3f} | {velocity:.2f} |"
        for due, stage, position, velocity in episodes[first].subgoals
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[1], formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument("--run", required=True, help="a HiTS run on Platforms-v1, e.g. hits_seed0")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4], help="env seeds (goal positions)")
    parser.add_argument("--max-gap", type=int, default=40, help="longest Δt between subgoals (≤ Δt_max)")
    parser.add_argument(
        "--waypoints",
        type=lambda text: [step if step == "end" else int(step) for step in text.split(",")],
        help="steps of the script whose states are the subgoals, e.g. 38,78,118,end ('end': the script's last "
        "step in each env seed; default: from --max-gap)",
    )
    parser.add_argument("--name", default="", help="suffix of the written file: oracle_<run><name>.md")
    args = parser.parse_args(argv)

    import gymnasium as gym
    import torch as th

    import sb3_hits_envs  # noqa: F401
    from sb3_hits import HiTS

    th.set_num_threads(1)
    model_path = reproduce.checkpoint_files(RESULTS / "checkpoints" / args.run) / "model.zip"
    if not model_path.exists():
        sys.exit(
            f"No checkpoint at {model_path}: name a HiTS run of benchmarks/results/Platforms-v1 (e.g. hits_seed0)."
        )
    # The run's own env: some variants change its constructor's arguments (``--env-kwarg``).
    env_kwargs = reproduce.recorded_env_kwargs("Platforms-v1", args.run)
    model = HiTS.load(model_path, env=gym.make("Platforms-v1", **env_kwargs))
    if args.max_gap > model.delta_t_max:
        sys.exit(f"--max-gap {args.max_gap} exceeds the run's Δt_max of {model.delta_t_max:g} steps.")
    episodes, script_steps = {}, {}
    for seed in args.seeds:
        reference = scripted_reference(seed, env_kwargs)
        script_steps[seed] = len(reference.stages)
        last = len(reference.stages) - 1
        steps = [
            last if step == "end" else step for step in args.waypoints or waypoint_steps(reference.stages, args.max_gap)
        ]
        try:
            check_waypoints(steps, len(reference.stages), model.delta_t_max)
        except ValueError as error:
            sys.exit(str(error))
        episodes[seed] = run_oracle(model, reference, seed, steps, env_kwargs)
        episode = episodes[seed]
        print(
            f"env seed {seed}: script solves at step {script_steps[seed]}; lower level "
            f"{'solves at step ' + str(episode.steps) if episode.success else 'fails'}",
            flush=True,
        )
    arguments = argv if argv is not None else sys.argv[1:]
    command = "python benchmarks/investigations/platforms_oracle.py " + " ".join(arguments)
    output = RESULTS / f"oracle_{args.run}{args.name}.md"
    output.write_text(report(args.run, command.strip(), episodes, script_steps))
    print(f"wrote {output}")


if __name__ == "__main__":
    main()
