"""
Platforms on pymunk (Platforms-v1) against the original's Box2D physics (PlatformsBox2D-v1): how forgiving is each?

The scripted controller of ``sb3_hits_envs.platforms.scripted`` solves both. This script measures, per engine, over a
grid of launch phases (the controller's one timing choice) and with Gaussian noise added to its actions:

* the share of episodes that reach the goal and the mean steps to the goal;
* the share that get the ball onto platform1 (the transfer the learned lower levels miss on Platforms-v1);
* during the ride up on platform1, the largest gap between ball and platform (how much the ball hops);
* the ball's travel speed on the ground under full force (distance per step over steps 40 to 79 from the start),
  beside the reported (clipped) velocity: an engine that integrates positions after the force moves the ball
  faster than the clip it then reports;
* the full-force launches from the start (one per waiting time 0 … 129 steps) that ride the elevator up.

With ``--original`` (needs the original env's package and the physics library its package imports, neither of which
this project depends on: ``pip install --no-deps dyn_rl_benchmarks==1.0.3 roboball2d==0.1.7``) it also steps the
original's ``PlatformsEnv`` beside PlatformsBox2D-v1 under the scripted controller's actions (noise
``--original-noise``), once with one original env through all episodes (as it was trained) and once with a new one
per episode, and counts the episodes whose observations agree, the steps whose rewards differ and the episodes
each solves.

With ``--runs``, it also evaluates trained HiTS models of ``benchmarks/results/<env>/checkpoints/<run>/`` on each
engine (deterministic and sampled, ``--episodes`` episodes from env seed 100 on): a policy that depends on the
details of one engine's contacts fails on the other.

Usage::

    python benchmarks/investigations/platforms_engines.py --original --runs Platforms-v1/hits-released_seed0 \
        --output benchmarks/results/Platforms-v1/engines.md
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.metadata
import pathlib
import sys
import types
from collections.abc import Callable, Iterator
from typing import Any, TypedDict

import numpy as np

from sb3_hits_envs.platforms.platforms import BALL_RADIUS, PLATFORM_SIZE, PlatformsEnv
from sb3_hits_envs.platforms.platforms_box2d import PlatformsBox2DEnv
from sb3_hits_envs.platforms.scripted import ScriptedController

RESULTS = pathlib.Path(__file__).resolve().parent.parent / "results"

ENGINES: dict[str, Callable[[], PlatformsEnv]] = {
    "pymunk (Platforms-v1)": PlatformsEnv,
    "pymunk, original platform1 velocity": lambda: PlatformsEnv(original_platform1_velocity=True),
    "Box2D, original platform1 velocity (PlatformsBox2D-v1)": PlatformsBox2DEnv,
    "Box2D, true platform1 velocity": lambda: PlatformsBox2DEnv(original_platform1_velocity=False),
}


def _as_twin_observation(original_obs: dict[str, Any]) -> dict[str, Any]:
    return {"observation": _original_observation(original_obs), "desired_goal": original_obs["desired_goal"]}


def _noisy_action(controller: ScriptedController, obs: dict[str, Any], noise: float, rng: Any) -> np.ndarray:
    return np.clip(controller(obs) + noise * rng.standard_normal(1), -1.0, 1.0).astype(np.float32)


def run_episode(env: PlatformsEnv, launch_phase: float, noise: float, seed: int) -> tuple[bool, int, bool, float]:
    """
    One episode of the scripted controller with Gaussian action noise.

    :param env: the env (unwrapped; 500 steps at most)
    :param launch_phase: the controller's launch phase (rad)
    :param noise: standard deviation of the noise added to every action (then clipped to [-1, 1])
    :param seed: seeds the env and the noise
    :return: success, steps, whether the ball got onto platform1, largest ball-platform1 gap during the ride (m)
    """
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    controller = ScriptedController(launch_phase=launch_phase)
    on_platform1, largest_gap = False, 0.0
    for step in range(500):
        obs, _, terminated, _, _ = env.step(_noisy_action(controller, obs, noise, rng))
        o = obs["observation"]
        ball_x, ball_y, platform1_y = float(o[0]), float(o[1]), float(o[10])
        above_platform1 = 0.0 <= ball_x <= 0.5 and ball_y > platform1_y
        if above_platform1 and env.trigger_active:
            gap = ball_y - (platform1_y + PLATFORM_SIZE[1] / 2) - BALL_RADIUS
            if gap < 0.02:
                on_platform1 = True
            if on_platform1:
                largest_gap = max(largest_gap, gap)
        if terminated:
            return True, step + 1, on_platform1, largest_gap
    return False, 500, on_platform1, largest_gap


def _package_version(name: str) -> str:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "(version unknown)"


@contextlib.contextmanager
def _gym_for_original() -> Iterator[None]:
    """
    Let the original env's module import: it subclasses gym 0.21's ``GoalEnv`` and uses its spaces, which newer
    gym releases no longer have. For the import only, ``gym`` is a stand-in built on Gymnasium.
    """
    import gymnasium
    from gymnasium.utils import seeding

    gym = types.ModuleType("gym")
    gym.GoalEnv, gym.Env, gym.spaces = gymnasium.Env, gymnasium.Env, gymnasium.spaces  # type: ignore[attr-defined]
    utils = types.ModuleType("gym.utils")
    utils.seeding = seeding  # type: ignore[attr-defined]
    envs, registration = types.ModuleType("gym.envs"), types.ModuleType("gym.envs.registration")
    registration.register = lambda *args, **kwargs: None  # type: ignore[attr-defined]
    stand_ins = {"gym": gym, "gym.spaces": gymnasium.spaces, "gym.utils": utils, "gym.envs": envs}
    stand_ins["gym.envs.registration"] = registration
    saved = {name: sys.modules.get(name) for name in stand_ins}
    sys.modules.update(stand_ins)
    try:
        yield
    finally:
        for name, module in saved.items():
            if module is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = module


class OriginalComparison(TypedDict):
    """How far the original env and PlatformsBox2D-v1 agree over a set of scripted episodes."""

    episodes: int
    agreeing: int  # episodes whose observations agree to 1e-4 at every step both envs ran
    largest: float  # the largest observation difference over all episodes
    mismatched_steps: int  # steps (both envs running) whose rewards differ
    solved_same_step: int
    solved_different_steps: int
    solved_original_only: int
    solved_twin_only: int


def _original_observation(obs: dict[str, Any]) -> np.ndarray:
    parts = obs["observation"]
    keys = ("position", "velocity", "ang_vel", "platform0", "platform1")
    return np.concatenate([np.asarray(parts[key], dtype=np.float64) for key in keys])


def _compare_episode(
    original: Any, twin: PlatformsBox2DEnv, phase: float, noise: float, seed: int
) -> tuple[float, int, int | None, int | None]:
    """
    One scripted episode on both envs with the same actions; the twin gets the original's goal.

    The twin's observations drive the controller (the original's, once the twin has solved); each env runs until
    it solves or 500 steps have passed, and observations and rewards are compared while both run.

    :return: the largest observation difference, the steps whose rewards differ, and the step at which the
        original and the twin solved (``None``: not solved)
    """
    rng = np.random.default_rng(seed)
    original_obs = original.reset()
    obs, _ = twin.reset(seed=seed)
    twin._goal = np.asarray(original_obs["desired_goal"], dtype=np.float32)
    obs["desired_goal"] = twin._goal.copy()
    controller = ScriptedController(launch_phase=phase)
    largest, mismatches = 0.0, 0
    original_solved_at: int | None = None
    twin_solved_at: int | None = None
    for step in range(500):
        original_running, twin_running = original_solved_at is None, twin_solved_at is None
        if not (original_running or twin_running):
            break
        acting_obs = obs if twin_running else _as_twin_observation(original_obs)
        action = _noisy_action(controller, acting_obs, noise, rng)
        if original_running:
            original_obs, original_reward, _, _ = original.step(action.astype(np.float64))
            original_solved_at = step if original_reward == 0.0 else None
        if twin_running:
            obs, reward, terminated, _, _ = twin.step(action)
            twin_solved_at = step if terminated else None
        if original_running and twin_running:
            difference = np.abs(_original_observation(original_obs) - np.asarray(obs["observation"]))
            largest = max(largest, float(difference.max()))
            mismatches += original_reward != reward
    return largest, mismatches, original_solved_at, twin_solved_at


def original_difference(phases: np.ndarray, noise: float, seeds: int, one_world: bool = True) -> OriginalComparison:
    """
    Step the original's ``PlatformsEnv`` beside PlatformsBox2D-v1 with the scripted controller's noisy actions.

    Observations are compared from the first step on: after a reset the original still shows the platforms where
    the last episode left them.

    :param phases: the controller's launch phases (rad)
    :param noise: standard deviation of the Gaussian noise added to every action
    :param seeds: env and noise seeds per phase
    :param one_world: one original env through all the episodes, as in its training (its reset moves the ball back
        but keeps the Box2D world), or a new one per episode (a new world, as the twin builds in every reset)
    :return: the comparison's counts
    """
    with _gym_for_original():
        from dyn_rl_benchmarks.envs.platforms_env import PlatformsEnv as OriginalPlatformsEnv
    global_state = np.random.get_state()  # noqa: NPY002 (the original draws its goals from NumPy's global generator)
    np.random.seed(0)  # noqa: NPY002
    try:
        original, twin = OriginalPlatformsEnv(), PlatformsBox2DEnv()
        episodes = []
        for phase in phases:
            for seed in range(seeds):
                original = original if one_world else OriginalPlatformsEnv()
                episodes.append(_compare_episode(original, twin, float(phase), noise, seed))
    finally:
        np.random.set_state(global_state)  # noqa: NPY002
    solved = [(original_at, twin_at) for _, _, original_at, twin_at in episodes]
    return {
        "episodes": len(episodes),
        "agreeing": sum(largest < 1e-4 for largest, *_ in episodes),
        "largest": max((largest for largest, *_ in episodes), default=0.0),
        "mismatched_steps": sum(mismatches for _, mismatches, *_ in episodes),
        "solved_same_step": sum(a is not None and a == b for a, b in solved),
        "solved_different_steps": sum(a is not None and b is not None and a != b for a, b in solved),
        "solved_original_only": sum(a is not None and b is None for a, b in solved),
        "solved_twin_only": sum(a is None and b is not None for a, b in solved),
    }


def ground_motion(env: PlatformsEnv) -> dict[str, object]:
    """Travel speed under full force and the waiting times whose full-force launch rides the elevator."""
    env.reset(seed=0)
    positions, velocities = [], []
    for _ in range(80):
        obs, *_ = env.step(np.ones(1, dtype=np.float32))
        positions.append(float(obs["observation"][0]))
        velocities.append(float(obs["observation"][2]))
    rides = [wait for wait in range(130) if _launch_rides_elevator(env, wait)]
    return {
        "travel_speed": (positions[79] - positions[40]) / 39 * 60.0,
        "reported_speed": float(np.mean(velocities[40:80])),
        "rides": rides,
    }


def _launch_rides_elevator(env: PlatformsEnv, wait: int) -> bool:
    obs, _ = env.reset(seed=0)
    for step in range(300):
        obs, *_ = env.step(np.array([0.0 if step < wait else 1.0], dtype=np.float32))
        x, y = float(obs["observation"][0]), float(obs["observation"][1])
        if x > 0.55 and y > -0.5:
            return True
        if y < -0.7:
            return False
    return False


def measure(phases: np.ndarray, noises: list[float], seeds: int) -> list[dict[str, object]]:
    """Run every engine over the phase grid, each noise level and ``seeds`` seeds per cell."""
    rows: list[dict[str, object]] = []
    for name, make in ENGINES.items():
        env = make()
        for noise in noises:
            results = [run_episode(env, phase, noise, seed) for phase in phases for seed in range(seeds)]
            successes = [r for r in results if r[0]]
            rows.append(
                {
                    "engine": name,
                    "noise": noise,
                    "episodes": len(results),
                    "success": len(successes) / len(results),
                    "onto_platform1": float(np.mean([r[2] for r in results])),
                    "steps_to_goal": float(np.mean([r[1] for r in successes])) if successes else float("nan"),
                    "largest_gap": float(np.max([r[3] for r in results])),
                }
            )
            print(rows[-1], flush=True)
    return rows


def evaluate_runs(runs: list[str], episodes: int) -> list[dict[str, object]]:
    """Evaluate each run's final model on each engine, deterministic and sampled."""
    import gymnasium as gym
    import reproduce

    from sb3_hits import HiTS
    from sb3_hits.evaluation import evaluate_hierarchy

    rows: list[dict[str, object]] = []
    for run in runs:
        env_id, name = run.split("/")
        for engine, make in ENGINES.items():
            env = gym.wrappers.TimeLimit(make(), max_episode_steps=500)
            model_path = reproduce.checkpoint_files(RESULTS / env_id / "checkpoints" / name) / "model.zip"
            model = HiTS.load(model_path, env=env)
            for deterministic in (True, False):
                result = evaluate_hierarchy(model, env, n_eval_episodes=episodes, deterministic=deterministic, seed=100)
                rows.append(
                    {
                        "run": run,
                        "steps": model.num_timesteps,
                        "engine": engine,
                        "policy": "deterministic" if deterministic else "sampled",
                        "success": result["success_rate"],
                        "length": float(np.mean(result["lengths"])),
                    }
                )
                print(rows[-1], flush=True)
    return rows


def runs_to_markdown(rows: list[dict[str, object]]) -> list[str]:
    lines = [
        "",
        "## Trained policies on each engine",
        "",
        "| run (trained on) | steps | engine | policy | success | mean episode length |",
        "|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['run']} | {row['steps']:,} | {row['engine']} | {row['policy']} | {row['success']:.2f} | "
            f"{row['length']:.0f} |"
        )
    return lines


def motion_to_markdown(motions: dict[str, dict[str, object]]) -> list[str]:
    lines = [
        "",
        "## The ball on the ground under full force",
        "",
        "| engine | travel speed (m/s) | reported velocity (m/s) | waiting times whose launch rides the elevator |",
        "|---|---|---|---|",
    ]
    for engine, motion in motions.items():
        rides = motion["rides"]
        assert isinstance(rides, list)
        span = f"{len(rides)} of 130 ({rides[0]} … {rides[-1]})" if rides else "none"
        lines.append(f"| {engine} | {motion['travel_speed']:.3f} | {motion['reported_speed']:.3f} | {span} |")
    return lines


def original_to_markdown(original: dict[str, Any]) -> str:
    """
    The comparison with the original env as a paragraph.

    :param original: ``version``, ``noise``, ``seeds`` and the :class:`OriginalComparison` of each way of running
        the original (``one world``, ``a new world per episode``)
    """
    text = (
        f"The original's `PlatformsEnv` (dyn_rl_benchmarks {original['version']}) stepped beside PlatformsBox2D-v1 "
        f"with the same actions: the scripted controller at each launch phase, noise σ = {original['noise']}, "
        f"{original['seeds']} seeds per phase."
    )
    for name in ("one world", "a new world per episode"):
        counts: OriginalComparison = original[name]
        text += (
            f" With {name} for the original: observations agree to 1e-4 at every step in {counts['agreeing']} of "
            f"{counts['episodes']} episodes (largest difference {counts['largest']:.2g}); solved at the same step "
            f"{counts['solved_same_step']}, at different steps {counts['solved_different_steps']}, by the original "
            f"only {counts['solved_original_only']}, by the twin only {counts['solved_twin_only']}; steps whose "
            f"rewards differ: {counts['mismatched_steps']}."
        )
    return text


def to_markdown(
    rows: list[dict[str, object]],
    command: str,
    run_rows: list[dict[str, object]],
    motions: dict[str, dict[str, object]] | None = None,
    original: dict[str, Any] | None = None,
) -> str:
    lines = [
        "# Platforms: pymunk against the original's Box2D physics, under the scripted controller",
        "",
        "| engine | action noise σ | episodes | success | ball onto platform1 | mean steps to goal | "
        "largest ball–platform1 gap on the ride (m) |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['engine']} | {row['noise']} | {row['episodes']} | {row['success']:.2f} | "
            f"{row['onto_platform1']:.2f} | {row['steps_to_goal']:.0f} | {row['largest_gap']:.3f} |"
        )
    if motions:
        lines += motion_to_markdown(motions)
    if original:
        lines += ["", "## PlatformsBox2D-v1 beside the original env", "", original_to_markdown(original)]
    if run_rows:
        lines += runs_to_markdown(run_rows)
    lines += ["", "Produced by:", "", f"    {command}", ""]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--phases", type=int, default=41, help="launch phases on a grid over [0.5, 3.5] rad")
    parser.add_argument("--noises", type=float, nargs="+", default=[0.0, 0.3, 0.6])
    parser.add_argument("--seeds", type=int, default=3, help="env and noise seeds per phase")
    parser.add_argument(
        "--runs", nargs="*", default=[], help="trained runs as <env>/<run>, e.g. Platforms-v1/hits_seed0"
    )
    parser.add_argument("--episodes", type=int, default=30, help="evaluation episodes per run, engine and policy")
    parser.add_argument("--original", action="store_true", help="also step the original env beside the Box2D twin")
    parser.add_argument("--original-noise", type=float, default=0.3, help="action noise σ of that comparison")
    parser.add_argument("--output", type=pathlib.Path, default=None, help="write the markdown table here")
    args = parser.parse_args()
    phases = np.linspace(0.5, 3.5, args.phases)
    original = None
    if args.original:
        original = {"version": _package_version("dyn_rl_benchmarks"), "noise": args.original_noise, "seeds": args.seeds}
        for name, one_world in (("one world", True), ("a new world per episode", False)):
            original[name] = original_difference(phases, args.original_noise, args.seeds, one_world)
            print(name, original[name], flush=True)
    rows = measure(phases, args.noises, args.seeds)
    motions = {name: ground_motion(make()) for name, make in ENGINES.items()}
    run_rows = evaluate_runs(args.runs, args.episodes)
    command = (
        f"python benchmarks/investigations/platforms_engines.py --phases {args.phases} --noises "
        f"{' '.join(str(n) for n in args.noises)} --seeds {args.seeds}"
        + (f" --original --original-noise {args.original_noise}" if args.original else "")
        + (f" --runs {' '.join(args.runs)} --episodes {args.episodes}" if args.runs else "")
        + (f" --output {args.output}" if args.output else "")
    )
    table = to_markdown(rows, command, run_rows, motions, original)
    print(table)
    if args.output is not None:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(table)


if __name__ == "__main__":
    main()
