"""AntFourRooms-v1 is solvable by a lower level that reaches subgoals (benchmarks/ant_solvability.py)."""

from __future__ import annotations

import pathlib
import sys
from collections.abc import Iterator

import gymnasium as gym
import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2] / "benchmarks"))

import ant_solvability

from sb3_hits_envs.mujoco.ant_four_rooms import AntFourRoomsEnv


@pytest.fixture()
def env() -> Iterator[AntFourRoomsEnv]:
    made = gym.make("AntFourRooms-v1")
    yield made.unwrapped
    made.close()


def test_goal_region_points_span_every_room() -> None:
    points = ant_solvability.goal_region_points()
    assert len(points) == 20
    corners = {tuple(np.abs(point[:2])) for point in points}
    assert corners == {(1.0, 1.0), (1.0, 6.0), (6.0, 1.0), (6.0, 6.0), (3.5, 3.5)}
    assert sorted({tuple(np.sign(point[:2])) for point in points}) == [(-1, -1), (-1, 1), (1, -1), (1, 1)]


def test_placements_stay_in_the_success_region_and_move_away_from_the_walls() -> None:
    candidates = ant_solvability.placements(np.array([1.0, 6.0, 0.5]))
    assert len(candidates) == 18  # 9 offsets, 2 headings
    np.testing.assert_array_equal(candidates[0][0], [0.0, 0.0])
    offsets = np.array([offset for offset, _ in candidates])
    assert np.all(np.abs(offsets) < 0.4)
    # From (1, 6) the room's centre (4, 4) lies towards +x, -y.
    assert np.all(offsets[:, 0] >= 0.0) and np.all(offsets[:, 1] <= 0.0)


def test_the_ant_stands_at_every_goal_and_the_env_says_so(env: AntFourRoomsEnv) -> None:
    checks = [ant_solvability.stand_at_goal(env, goal) for goal in ant_solvability.goal_region_points()]
    assert [check.passed for check in checks] == [True] * 20
    for check in checks:
        # The settled ant is within the env's thresholds of the goal (0.4, 0.4, 0.2).
        assert check.offset is not None and np.all(np.abs(check.offset) < 0.4)


def test_a_subgoal_inside_a_wall_is_not_where_the_ant_can_stand(env: AntFourRoomsEnv) -> None:
    # The centre of the cross, inside the walls: no placement within the thresholds succeeds.
    check = ant_solvability.stand_at_goal(env, np.array([0.0, 0.0, 0.5]))
    assert not check.passed and check.offset is None and check.subgoal_in_space


def test_the_wall_stops_the_ant_and_the_doorway_lets_it_through(env: AntFourRoomsEnv) -> None:
    beside = ant_solvability.kick_towards_wall(env, 2.0)
    through = ant_solvability.kick_towards_wall(env, 5.0)
    torso_radius = 0.25
    assert beside[:, 0].min() > 0.5 + torso_radius  # the wall's face at x = 0.5
    assert through[:, 0].min() < -0.5 - torso_radius  # into the next room


def test_route_runs_through_the_doorways() -> None:
    np.testing.assert_allclose(
        ant_solvability.route(0, 1, np.array([-4.0, 4.0, 0.5])), [[2.0, 5.0], [-2.0, 5.0], [-4.0, 4.0]]
    )
    # Opposite rooms: through the neighbour nearer to the goal (room 3 for a goal near it).
    waypoints = ant_solvability.route(0, 2, np.array([-2.0, -5.0, 0.5]))
    np.testing.assert_allclose(waypoints, [[5.0, 2.0], [5.0, -2.0], [2.0, -5.0], [-2.0, -5.0], [-2.0, -5.0]])


def test_a_scripted_trot_walks_to_goals_in_other_rooms() -> None:
    env = gym.make("AntFourRooms-v1")
    try:
        # Seed 0 starts in the room opposite the goal, seeds 1-5 next to it; measured: solved in 591, 254, 421, 391,
        # 349 and 373 steps.
        results = [ant_solvability.walk_episode(env, seed) for seed in range(6)]
    finally:
        env.close()
    assert all(success for success, _ in results)
    assert all(steps < 700 for _, steps in results)
