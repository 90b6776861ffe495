"""
Tennis2D on pymunk (Tennis2D-v1) against the original's Box2D physics (Tennis2DBox2D-v1): how do the tasks differ?

Runs the same random policy (a uniform action held for ``--hold`` steps; the same action sequence on every engine)
for ``--episodes`` episodes per engine, one env per engine reset between episodes as in training, and measures:

* the share of episodes in which the racket touches the ball, and the random policy's success rate;
* the racket centre's speed (median and 90th percentile over all steps), from the joints' unclipped state;
* the ball's spin at reset, and for the balls that reach x = 1.3 m before the racket touches them: the step at
  which they do and their vx there, split by spin at reset (the original carried a rolling ball's spin, about
  ±100 rad/s, into the next episode; a ball that rolled away behind the robot leaves about +100 rad/s, which
  makes the next ball skid less at its first bounce: resets are split at +20 rad/s).

With ``--roboball2d`` (needs the original's physics library, which this project does not depend on:
``pip install --no-deps roboball2d==0.1.7``; its physics needs only Box2D and NumPy) it also steps roboball2d's
``B2World`` beside ``Tennis2DBox2D-v1`` (one world and one env through all the episodes, as the original) with the
same balls and actions and reports the largest difference of ball and joint states and bounce counts.

Usage::

    python benchmarks/investigations/tennis_engines.py --episodes 1000 --roboball2d \\
        --output benchmarks/results/Tennis2D-v1/engines.md
"""

from __future__ import annotations

import argparse
import math
import pathlib
from collections.abc import Callable
from typing import Any

import numpy as np

from sb3_hits_envs.tennis2d import Tennis2DEnv
from sb3_hits_envs.tennis2d.tennis2d_box2d import Tennis2DBox2DEnv

ARRIVAL_X = 1.3  # m: just in front of the robot's base at x = 1
FAST_SPIN = 20.0  # rad/s: a carried-over rolling spin, well above the gun's N(0, 5)

ENGINES: dict[str, Callable[[], Tennis2DEnv]] = {
    "pymunk (Tennis2D-v1)": Tennis2DEnv,
    "Box2D, carried-over spin (Tennis2DBox2D-v1)": Tennis2DBox2DEnv,
    "Box2D, the gun's spin": lambda: Tennis2DBox2DEnv(original_ball_spin=False),
}


def held_random_actions(seed: int, steps: int, hold: int) -> np.ndarray:
    """
    Uniform actions in [-1, 1]³, each held for ``hold`` steps.

    :param seed: seed of the actions
    :param steps: number of actions
    :param hold: steps each action is held
    :return: array of shape ``(steps, 3)``
    """
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1.0, 1.0, size=(math.ceil(steps / hold), 3)).astype(np.float32)
    return np.repeat(actions, hold, axis=0)[:steps]


def racket_speed(env: Tennis2DEnv) -> float:
    """
    Speed of the racket's centre from the links' state (not the clipped observation).

    :param env: a Tennis2D env (either engine)
    :return: the speed in m/s
    """
    absolute, angular = np.asarray(env._link_angles()), np.asarray(env._link_angular_velocities())
    joint_angles = np.diff(absolute, prepend=0.0)
    joint_velocities = np.diff(angular, prepend=0.0)
    return float(np.hypot(*env._subgoal_racket_velocity(joint_angles, joint_velocities)))


def run_engine(make_env: Callable[[], Tennis2DEnv], episodes: int, hold: int) -> dict[str, Any]:
    """
    Random-policy statistics of one engine over ``episodes`` episodes (reset seeds 0, 1, …) of one env.

    :param make_env: builds the env
    :param episodes: episodes to run
    :param hold: steps each random action is held
    :return: the statistics of the table (rates, racket speeds, spins at reset, arrivals by spin)
    """
    env = make_env()
    hits, successes, speeds, spins = 0, 0, [], []
    arrivals: dict[bool, list[tuple[int, float]]] = {False: [], True: []}
    for episode in range(episodes):
        observation, _ = env.reset(seed=episode)
        spin = float(observation["observation"][10]) * env.spin_scale
        spins.append(spin)
        arrival = None
        info: dict[str, Any] = {}
        for step, action in enumerate(held_random_actions(episode, 500, hold)):
            observation, _, terminated, _, info = env.step(action)
            speeds.append(racket_speed(env))
            x, _, vx, _, _ = env._ball_state()
            if arrival is None and info["racket_hits"] == 0 and x <= ARRIVAL_X:
                arrival = (step + 1, vx)
            if terminated:
                break
        hits += info["racket_hits"] > 0
        successes += bool(info["is_success"])
        if arrival is not None:
            arrivals[spin > FAST_SPIN].append(arrival)
    return {
        "hit_rate": hits / episodes,
        "success_rate": successes / episodes,
        "racket_speed_median": float(np.median(speeds)),
        "racket_speed_p90": float(np.percentile(speeds, 90)),
        "reset_spin_abs_median": float(np.median(np.abs(spins))),
        "fast_spin_share": float(np.mean(np.asarray(spins) > FAST_SPIN)),
        "arrivals": {fast: _arrival_summary(rows) for fast, rows in arrivals.items()},
    }


def _arrival_summary(rows: list[tuple[int, float]]) -> dict[str, float] | None:
    if not rows:
        return None
    steps, velocities = np.array([row[0] for row in rows]), np.array([row[1] for row in rows])
    return {"n": len(rows), "step_mean": steps.mean(), "step_std": steps.std(), "vx_mean": velocities.mean()}


def roboball2d_difference(episodes: int, hold: int) -> float:
    """
    Largest difference between roboball2d's ``B2World`` and Tennis2DBox2D-v1 stepped side by side.

    One world and one env live through all the episodes, as in the original (so the spin and the joints' solver
    state carry over on both); every episode gets the env's ball and the same held random actions. A bounce
    counted on one side only counts as a difference of 1.

    :param episodes: episodes of 500 steps
    :param hold: steps each random action is held
    :return: the largest absolute difference of ball and joint states or bounce counts
    """
    from roboball2d.ball import BallConfig
    from roboball2d.ball_gun import DefaultBallGun
    from roboball2d.physics import B2World
    from roboball2d.robot import DefaultRobotConfig, DefaultRobotState

    class SameBall(DefaultBallGun):
        """Shoots the ball the env drew (roboball2d leaves its spin alone, as the env does)."""

        def __init__(self, config: Any, env: Tennis2DBox2DEnv) -> None:
            super().__init__(config)
            self.env = env

        def shoot(self) -> Any:
            return list(self.env._ball.position), 0.0, list(self.env._ball.linearVelocity), 0.0

    env = Tennis2DBox2DEnv()
    robot_config = DefaultRobotConfig()
    robot_config.linear_damping, robot_config.angular_damping = env.linear_damping, env.angular_damping
    ball_config = BallConfig()
    world = B2World(robot_configs=robot_config, ball_configs=[ball_config], visible_area_width=6.0)
    initial = DefaultRobotState(
        robot_config=robot_config,
        generalized_coordinates=list(env.initial_joint_angles),
        generalized_velocities=[0.0, 0.0, 0.0],
    )
    gun = SameBall(ball_config, env)
    world.reset(initial, [gun])  # the original's env reset once in its constructor
    largest = 0.0
    for episode in range(episodes):
        env.reset(seed=episode)
        world.reset(initial, [gun])
        bounces = 0
        for action in held_random_actions(episode, 500, hold):
            env.step(action)
            state = world.step([float(value) for value in action], relative_torques=True)
            bounces += state.ball_hits_floor is not None
            ball, joints = state.balls[0], state.robots[0].joints
            theirs = [*ball.position, *ball.linear_velocity, ball.angular_velocity, bounces]
            theirs += [joint.angle for joint in joints] + [joint.angular_velocity for joint in joints]
            ours = [*env._ball_state(), env._n_bounces]
            ours += [joint.angle for joint in env._joints] + [joint.speed for joint in env._joints]
            largest = max(largest, float(np.max(np.abs(np.subtract(ours, theirs)))))
    return largest


def to_markdown(
    results: dict[str, dict[str, Any]], args: argparse.Namespace, difference: tuple[int, float] | None
) -> list[str]:
    lines = [
        "# Tennis2D: pymunk against the original's Box2D physics",
        "",
        f"Command: `python benchmarks/investigations/tennis_engines.py --episodes {args.episodes} --hold {args.hold}"
        + (" --roboball2d" if difference is not None else "")
        + (f" --output {args.output}`" if args.output else "`"),
        "",
        f"A random policy (uniform actions held for {args.hold} steps, the same sequence on every engine), "
        f"{args.episodes} episodes per engine, one env reset between episodes as in training.",
        "",
        "| engine | racket touches the ball | success | racket speed median / p90 (m/s) "
        f"| median \\|spin\\| at reset (rad/s) | resets with spin > {FAST_SPIN:.0f} rad/s "
        f"| ball at x = {ARRIVAL_X} m: step, vx (spin ≤ {FAST_SPIN:.0f}) | the same, spin > {FAST_SPIN:.0f} |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, row in results.items():
        arrivals = [_arrival_text(row["arrivals"][fast]) for fast in (False, True)]
        lines.append(
            f"| {name} | {row['hit_rate']:.3f} | {row['success_rate']:.3f} "
            f"| {row['racket_speed_median']:.2f} / {row['racket_speed_p90']:.2f} "
            f"| {row['reset_spin_abs_median']:.1f} | {row['fast_spin_share']:.2f} | {arrivals[0]} | {arrivals[1]} |"
        )
    if difference is not None:
        lines += [
            "",
            f"roboball2d's `B2World` stepped beside Tennis2DBox2D-v1 ({difference[0]} episodes of 500 steps in one "
            "world and one env, same balls and actions): largest difference of ball and joint states and bounce "
            f"counts {difference[1]:.3g}.",
        ]
    return lines


def _arrival_text(summary: dict[str, float] | None) -> str:
    if summary is None:
        return "–"
    return f"{summary['step_mean']:.1f} ± {summary['step_std']:.1f}, {summary['vx_mean']:.2f} m/s (n = {summary['n']})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=1000, help="episodes per engine")
    parser.add_argument("--hold", type=int, default=10, help="steps each random action is held")
    parser.add_argument("--roboball2d", action="store_true", help="also step roboball2d beside the Box2D twin")
    parser.add_argument("--output", type=pathlib.Path, default=None, help="write the markdown table here")
    args = parser.parse_args()
    results = {name: run_engine(make_env, args.episodes, args.hold) for name, make_env in ENGINES.items()}
    compared = min(args.episodes, 20)
    difference = (compared, roboball2d_difference(compared, args.hold)) if args.roboball2d else None
    lines = to_markdown(results, args, difference)
    print("\n".join(lines))
    if args.output is not None:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
