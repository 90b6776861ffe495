"""
Scripted checks that AntFourRooms-v1 can be solved by a lower level that reaches subgoals: no learning involved.

    python benchmarks/ant_solvability.py --episodes 24

It checks, and prints:

1. *Goals are subgoals the ant can stand at.* For goals at the corners and the centre of each room's goal region,
   the ant is placed (MuJoCo ``qpos``, at rest) on the goal's x, y, or up to 0.35 m towards the room's centre or
   turned by 45° where its legs would stand in a wall, and left to settle for 10 steps under zero controls: the
   env's own step must then report success (reward 0, ``terminated``, ``is_success``), the subgoal (goal x, y, z,
   vx = vy = 0) must lie in the env's subgoal space, and the settled state must achieve it by the subgoal spec's
   own criterion.
2. *Walls block and doorways let through.* The ant is given 8 m/s towards the central wall, once beside the
   wall (its torso must stop before the wall's face at |x| = 0.5) and once in line with a doorway (it must cross
   into the next room).
3. *A scripted controller walks from room to room.* An open-loop trot whose direction is chosen each step from
   the ant's position and heading (in the ant's frame: one of four gaits) follows waypoints through the doorways
   to the goal; it counts the episodes of the env's own start and goal distribution it solves within T = 700.

What this proves: the env's goals are states the ant reaches and rests in, expressible as subgoals and detected
by the env's success check; the walls and doorways act as the layout says; and the physics lets a simple
controller with the ant's true position and heading cross the rooms within the time limit. It does not prove
that HiTS's or HAC's lower level learns to walk, nor that the subgoals a higher level proposes are reachable
within their Δt.
"""

from __future__ import annotations

import argparse
import itertools
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

import sb3_hits_envs  # noqa: F401
from sb3_hits_envs.mujoco.ant_four_rooms import (
    GOAL_WALL_MARGIN,
    GOAL_XY_HIGH,
    ROOM_CENTRE,
    ROOM_SIGNS,
    AntFourRoomsEnv,
)

ENV_ID = "AntFourRooms-v1"
# Steps of zero controls for the ant placed at a goal to settle onto its legs (it starts at z = 0.75).
SETTLE_STEPS = 10
# Each leg's (hip, ankle) actuator in the env's actuator order (hip_4, ankle_4, hip_1, ankle_1, ...), legs 1-4.
LEG_ACTUATORS = ((2, 3), (4, 5), (6, 7), (0, 1))
# The trot's four gaits: (hip signs of legs 1-4, ankle phase lag) and the direction each walks in the ant's
# frame (measured: about 2.3-2.6 m per 100 steps).
GAITS = {
    (0.0, 1.0): ((1.0, 1.0, 1.0, 1.0), np.pi / 2),
    (0.0, -1.0): ((1.0, 1.0, 1.0, 1.0), 3 * np.pi / 2),
    (-1.0, 0.0): ((1.0, -1.0, 1.0, -1.0), np.pi / 2),
    (1.0, 0.0): ((1.0, -1.0, 1.0, -1.0), 3 * np.pi / 2),
}
GAIT_FREQUENCY = 0.6
"""Radians of the trot's phase per env step (0.3 s)."""
WAYPOINT_RADIUS = 0.6
# Doorway centres between adjacent rooms (room indices as ROOM_SIGNS: 0 (+,+), then counter-clockwise).
DOORWAYS: dict[tuple[int, int], tuple[float, float]] = {
    (0, 1): (0.0, 5.0),
    (1, 2): (-5.0, 0.0),
    (2, 3): (0.0, -5.0),
    (0, 3): (5.0, 0.0),
}
# How far before and after a doorway's centre the route runs straight through it.
DOORWAY_LEAD = 2.0


@dataclass
class GoalCheck:
    """The result of standing the ant at one goal."""

    goal: np.ndarray
    offset: np.ndarray | None
    """Where, relative to the goal's x, y, the ant stood when it succeeded (``None``: at no placement)."""
    yaw: float | None
    """The heading it was placed with (radians)."""
    speed: float | None
    """Its torso's horizontal speed once settled (m/s)."""
    subgoal_in_space: bool
    subgoal_achieved: bool

    @property
    def passed(self) -> bool:
        """Whether the settled ant succeeds, and the goal is a subgoal of the space that this state achieves."""
        return self.offset is not None and self.subgoal_in_space and self.subgoal_achieved


def goal_region_points() -> list[np.ndarray]:
    """Corners and centre of each room's goal region (|x|, |y| in [1, 6]), at the goal heights' ends and middle."""
    points = []
    low, high = GOAL_WALL_MARGIN, GOAL_XY_HIGH
    for signs in ROOM_SIGNS:
        for (x, y), z in zip(
            [(low, low), (low, high), (high, low), (high, high), ((low + high) / 2, (low + high) / 2)],
            [0.45, 0.55, 0.5, 0.45, 0.55],
        ):
            points.append(np.array([signs[0] * x, signs[1] * y, z]))
    return points


def placements(goal: np.ndarray) -> list[tuple[np.ndarray, float]]:
    """
    Offsets from a goal's x, y and headings to place the ant at, nearest first, all inside the success region
    (|Δ| < 0.4): on a goal 0.5 m from a wall's face the ant's legs (reaching about 0.8 m along both axes, 1.1 m
    along one when it is turned by 45°) would stand in the wall, so it stands further in or turned.

    :param goal: x, y, z
    :return: (x, y offset, yaw in radians) pairs
    """
    steps = (0.0, 0.2, 0.35)
    # Towards the room's centre, whose side of the goal is away from the nearer walls.
    inward = -np.sign(goal[:2] - np.sign(goal[:2]) * ROOM_CENTRE)
    offsets = [np.array([dx, dy]) * inward for dx in steps for dy in steps]
    candidates = [(offset, yaw) for offset in offsets for yaw in (0.0, np.pi / 4)]
    return sorted(candidates, key=lambda candidate: float(np.linalg.norm(candidate[0])))


def stand_at_goal(env: AntFourRoomsEnv, goal: np.ndarray) -> GoalCheck:
    """
    Place the ant at rest near a goal's x, y (:func:`placements`, nearest first) and let it settle under zero
    controls for :data:`SETTLE_STEPS` steps: does the env's step then report success, and does the settled state
    achieve the goal as a subgoal (x, y, z, vx = vy = 0)?

    :param env: the unwrapped env
    :param goal: x, y, z
    """
    spec = env.subgoal_spec
    subgoal = np.array([*goal, 0.0, 0.0], dtype=np.float32)
    in_space = bool(spec.space.contains(subgoal))
    zeros = np.zeros(env.action_space.shape, dtype=np.float32)
    for offset, yaw in placements(goal):
        env.reset(seed=0, options={"goal": goal, "start": goal[:2] + offset})
        qpos = env.data.qpos.copy()
        qpos[3:7] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
        env.ant_env.set_state(qpos, env.data.qvel.copy())
        for _ in range(SETTLE_STEPS):
            observation, reward, terminated, _, info = env.step(zeros)
        if terminated and reward == 0.0 and info["is_success"]:
            achieved = spec.achieved_subgoal(observation["observation"])
            speed = float(np.linalg.norm(env.data.qvel[:2]))
            return GoalCheck(goal, offset, yaw, speed, in_space, bool(spec.is_achieved(achieved, subgoal)))
    return GoalCheck(goal, None, None, None, in_space, False)


def kick_towards_wall(env: AntFourRoomsEnv, y: float, speed: float = 8.0, steps: int = 20) -> np.ndarray:
    """
    Start the ant at (2, y) in room 0 with velocity (-speed, 0) under zero controls.

    :param env: the unwrapped env
    :param y: the lane: beside the central wall (|y| < 3.5) or through the doorway (3.5 < y < 6.5)
    :param speed: the initial speed towards -x
    :param steps: env steps to simulate
    :return: the torso's x, y per step
    """
    env.reset(seed=0, options={"goal": [5.0, -5.0, 0.5], "start": [2.0, y]})
    qvel = env.data.qvel.copy()
    qvel[0] = -speed
    env.ant_env.set_state(env.data.qpos.copy(), qvel)
    positions = []
    for _ in range(steps):
        observation, *_ = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        positions.append(observation["achieved_goal"][:2].copy())
    return np.array(positions)


def heading(env: AntFourRoomsEnv) -> float:
    """The torso's yaw (radians) from its orientation quaternion."""
    w, x, y, z = env.data.qpos[3:7]
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def gait_action(step: int, direction: tuple[float, float]) -> np.ndarray:
    """
    The trot's controls at ``step`` for one of the four directions of :data:`GAITS` (in the ant's frame).

    Diagonal legs (1 and 3, 2 and 4) swing together, half a period apart from the other pair; each ankle lags its
    hip by the gait's phase.
    """
    hip_signs, ankle_lag = GAITS[direction]
    action = np.zeros(8, dtype=np.float32)
    for leg, (hip, ankle) in enumerate(LEG_ACTUATORS):
        phase = GAIT_FREQUENCY * step + (0.0 if leg % 2 == 0 else np.pi)
        action[hip] = hip_signs[leg] * np.sin(phase)
        action[ankle] = np.sin(phase + ankle_lag)
    return action


def route(start_room: int, goal_room: int, goal_xy: np.ndarray) -> list[np.ndarray]:
    """
    Waypoints from a start room to a goal: straight through each doorway on the way (the shorter way round for
    the opposite room), then the goal.

    :param start_room: the room the ant starts in
    :param goal_room: the goal's room
    :param goal_xy: the goal's x, y
    """
    goal_xy = np.asarray(goal_xy[:2], dtype=np.float64)
    rooms = [start_room]
    if (goal_room - start_room) % 4 == 2:  # opposite rooms: through the neighbour nearer to the goal
        neighbours = [(start_room + 1) % 4, (start_room - 1) % 4]
        rooms.append(min(neighbours, key=lambda room: float(np.linalg.norm(ROOM_SIGNS[room] * 4.0 - goal_xy))))
    rooms.append(goal_room)
    waypoints = []
    for here, there in itertools.pairwise(rooms):
        first, second = sorted((here, there))
        door = np.array(DOORWAYS[(first, second)], dtype=np.float64)
        across = (ROOM_SIGNS[there] - ROOM_SIGNS[here]) / 2  # unit vector from one room to the other
        waypoints += [door - DOORWAY_LEAD * across, door + DOORWAY_LEAD * across]
    return [*waypoints, goal_xy]


def walk_episode(env: gym.Env, seed: int) -> tuple[bool, int]:
    """
    One episode of the env's start and goal distribution under the scripted controller.

    :param env: the registered env (with its time limit)
    :param seed: the episode's seed
    :return: whether the env reported success, and the steps taken
    """
    observation, _ = env.reset(seed=seed)
    ant: AntFourRoomsEnv = env.unwrapped  # type: ignore[assignment]
    waypoints = route(ant.room_of(observation["achieved_goal"]), ant.goal_room, observation["desired_goal"])
    for step in range(1, 10**6):
        position = observation["achieved_goal"][:2]
        if len(waypoints) > 1 and np.linalg.norm(waypoints[0] - position) < WAYPOINT_RADIUS:
            waypoints.pop(0)
        world = waypoints[0] - position
        yaw = heading(ant)
        body = np.array(
            [np.cos(yaw) * world[0] + np.sin(yaw) * world[1], -np.sin(yaw) * world[0] + np.cos(yaw) * world[1]]
        )
        direction = max(GAITS, key=lambda gait: float(np.dot(gait, body)))
        observation, _, terminated, truncated, info = env.step(gait_action(step, direction))
        if terminated or truncated:
            return bool(info["is_success"]), step
    raise AssertionError("unreachable: the env has a time limit")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=24, help="scripted-controller episodes (seeds 0, 1, ...)")
    args = parser.parse_args()
    env = gym.make(ENV_ID)
    ant: AntFourRoomsEnv = env.unwrapped  # type: ignore[assignment]

    print("1. The ant placed at rest on each goal (corners and centre of every room's goal region):")
    checks = [stand_at_goal(ant, goal) for goal in goal_region_points()]
    for check in checks:
        where = (
            "no placement succeeds"
            if check.offset is None or check.yaw is None or check.speed is None
            else f"settled at offset {np.round(check.offset, 2)}, yaw {np.degrees(check.yaw):.0f}°, "
            f"speed {check.speed:.2f} m/s: env success"
        )
        print(
            f"   goal {np.round(check.goal, 2)} (room {ant.room_of(check.goal)}): {where}; subgoal in space "
            f"{check.subgoal_in_space}, achieved {check.subgoal_achieved}"
        )
    print(f"   {sum(check.passed for check in checks)} of {len(checks)} goals pass")

    print("2. The ant sent at 8 m/s towards -x from x = 2:")
    beside, through = kick_towards_wall(ant, 2.0), kick_towards_wall(ant, 5.0)
    print(f"   beside the wall (y = 2): lowest torso x {beside[:, 0].min():.2f} (the wall's face is at x = 0.5)")
    print(f"   through the doorway (y = 5): lowest torso x {through[:, 0].min():.2f} (the next room is x < -0.5)")

    print(f"3. The scripted trot on {args.episodes} episodes of the env's own starts and goals (T = 700):")
    results = [walk_episode(env, seed) for seed in range(args.episodes)]
    solved = [steps for success, steps in results if success]
    print(f"   solved {len(solved)} of {len(results)}", end="")
    print(f", in {min(solved)}-{max(solved)} steps (median {int(np.median(solved))})" if solved else "")
    env.close()


if __name__ == "__main__":
    main()
