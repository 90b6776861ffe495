"""
AntFourRooms of the HAC benchmark (SPEC §3.4): a quadruped ant walks to a goal in another of four rooms.

Built on gymnasium-robotics' AntMaze (v5): its maze builder turns a custom ``maze_map`` into walls and
Gymnasium's ``Ant-v5`` provides the robot. The differences to SPEC's ant are listed in the class docstring.
"""

from __future__ import annotations

# Imported first: it picks MuJoCo's headless OpenGL backend before gymnasium-robotics imports mujoco.
from sb3_hits_envs.mujoco import mujoco_env  # isort: skip

import os
import sys
import xml.etree.ElementTree as ET
from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.envs.mujoco.ant_v5 import AntEnv
from gymnasium.utils.ezpickle import EzPickle
from gymnasium_robotics.core import GoalEnv
from gymnasium_robotics.envs.maze.ant_maze_v5 import AntMazeEnv
from gymnasium_robotics.envs.maze.maze_v4 import MazeEnv

from sb3_hits_envs.core import SubgoalSpec

# ---------------------------------------------------------------------------------------------------- geometry
CELL = 0.5
"""Side of a maze cell: every wall edge of SPEC's layout lies on this grid."""
ARENA_HALF = 8.0
"""The free arena is x, y in [-ARENA_HALF, ARENA_HALF], surrounded by walls one cell thick."""
WALL_HALF_THICKNESS = 0.5
CROSS_HALF_LENGTH = 3.5
"""The central cross of walls reaches 3.5 from the centre along each axis ..."""
DOOR_END = 6.5
"""... leaving a doorway from 3.5 to 6.5; stubs from the outer walls fill 6.5 to 8 (centre ±7.25, half 0.75)."""
WALL_HEIGHT = 1.0
ROOM_CENTRE = 4.0
ROOM_SIGNS = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
"""Quadrant signs (x, y) of rooms 0–3, counter-clockwise from the (+x, +y) room."""

# ------------------------------------------------------------------------------------------------------- task
FRAME_SKIP = 15
TIMESTEP = 0.02
GEAR = 15.0
GOAL_XY_HIGH = 6.0
GOAL_WALL_MARGIN = 1.0
"""Goals keep |x|, |y| >= 1.0: at least 0.5 from the cross walls, so every goal lies inside one room."""
GOAL_Z_RANGE = (0.45, 0.55)
GOAL_THRESHOLDS = np.array([0.4, 0.4, 0.2])
START_NOISE = 1.0
"""The ant starts at rest at its room's centre (±4, ±4) plus U(±START_NOISE) in x and y."""
SUBGOAL_MAX_Z = 1.0
SUBGOAL_MAX_SPEED = 3.0
SUBGOAL_THRESHOLDS = np.array([0.4, 0.4, 0.2, 0.8, 0.8])


def four_rooms_map() -> list[list[int]]:
    """
    The ``maze_map`` of the four rooms: 1 for a wall cell, 0 for a free one, on a grid of 0.5 m cells.

    :return: a 34 × 34 list of rows (row 0 at +y, column 0 at -x)
    """
    n_cells = round(2 * ARENA_HALF / CELL) + 2  # the arena plus one wall cell on each side
    half_span = n_cells * CELL / 2
    rows = []
    for row in range(n_cells):
        y = half_span - (row + 0.5) * CELL
        cells = []
        for column in range(n_cells):
            x = (column + 0.5) * CELL - half_span
            outer = abs(x) > ARENA_HALF or abs(y) > ARENA_HALF
            # Cells of the two wall lines through the centre, except in the doorways.
            on_line = (abs(y) < WALL_HALF_THICKNESS, abs(x) < WALL_HALF_THICKNESS)
            along = (abs(x), abs(y))
            wall = any(
                line and (length < CROSS_HALF_LENGTH or length > DOOR_END) for line, length in zip(on_line, along)
            )
            cells.append(int(outer or wall))
        rows.append(cells)
    return rows


FOUR_ROOMS_MAP = four_rooms_map()


def _wall_rectangles(maze_map: list[list[int]]) -> list[tuple[int, int, int, int]]:
    """
    Cover the wall cells with few rectangles (greedy: grow right, then down).

    The maze builder adds one box per wall cell; ~220 boxes make collision detection 3–4× slower than the same
    walls as ~20 boxes.

    :param maze_map: 1 for wall cells
    :return: rectangles as (first row, last row, first column, last column)
    """
    walls = np.array(maze_map) == 1
    covered = np.zeros_like(walls)
    rectangles = []
    n_rows, n_columns = walls.shape
    for row in range(n_rows):
        for column in range(n_columns):
            if not walls[row, column] or covered[row, column]:
                continue
            last_column = column
            while last_column + 1 < n_columns and walls[row, last_column + 1] and not covered[row, last_column + 1]:
                last_column += 1
            last_row = row
            while last_row + 1 < n_rows and np.all(
                walls[last_row + 1, column : last_column + 1] & ~covered[last_row + 1, column : last_column + 1]
            ):
                last_row += 1
            covered[row : last_row + 1, column : last_column + 1] = True
            rectangles.append((row, last_row, column, last_column))
    return rectangles


def _finish_model_xml(xml_path: str, maze_map: list[list[int]], width: int, height: int) -> None:
    """
    Adapt the MJCF written by the maze builder to SPEC: merged walls, timestep 0.02, motor gear 15, the goal
    site drawn as the success region, and an offscreen buffer large enough for the requested frames.

    :param xml_path: the builder's temporary MJCF file (rewritten in place)
    :param maze_map: the map the walls came from
    :param width: frame width
    :param height: frame height
    """
    tree = ET.parse(xml_path)
    root = tree.getroot()
    worldbody = root.find("worldbody")
    assert worldbody is not None
    for geom in list(worldbody.findall("geom")):
        if geom.get("name", "").startswith("block_"):
            worldbody.remove(geom)
    n_rows, n_columns = len(maze_map), len(maze_map[0])
    x_centre, y_centre = n_columns / 2 * CELL, n_rows / 2 * CELL
    for index, (first_row, last_row, first_column, last_column) in enumerate(_wall_rectangles(maze_map)):
        x = (first_column + last_column + 1) / 2 * CELL - x_centre
        y = y_centre - (first_row + last_row + 1) / 2 * CELL
        half_x = (last_column - first_column + 1) * CELL / 2
        half_y = (last_row - first_row + 1) * CELL / 2
        ET.SubElement(
            worldbody,
            "geom",
            name=f"wall_{index}",
            type="box",
            pos=f"{x} {y} {WALL_HEIGHT / 2}",
            size=f"{half_x} {half_y} {WALL_HEIGHT / 2}",
            contype="1",
            conaffinity="1",
            rgba="0.55 0.45 0.35 1",
        )
    option = root.find("option")
    assert option is not None
    option.set("timestep", str(TIMESTEP))
    for motor in root.iter("motor"):
        motor.set("gear", str(GEAR))
    for site in worldbody.iter("site"):
        if site.get("name") == "target":
            site.set("type", "ellipsoid")
            site.set("size", " ".join(str(value) for value in GOAL_THRESHOLDS))
            site.set("rgba", " ".join(str(value) for value in mujoco_env.GHOST_GOAL_RGBA))
    # Calmer look than Gymnasium's ant scene (black/white reflective floor, strong light); no shadows, which
    # cost most of a frame with software OpenGL.
    for texture in root.iter("texture"):
        if texture.get("name") == "texplane":
            texture.set("rgb1", "0.3 0.32 0.36")
            texture.set("rgb2", "0.36 0.38 0.42")
    for material in root.iter("material"):
        if material.get("name") == "MatPlane":
            material.set("reflectance", "0")
            material.set("texrepeat", "20 20")
    for light in worldbody.iter("light"):
        light.set("diffuse", "0.6 0.6 0.6")
        light.set("castshadow", "false")
    visual = root.find("visual")
    if visual is None:
        visual = ET.SubElement(root, "visual")
    global_ = visual.find("global")
    if global_ is None:
        global_ = ET.SubElement(visual, "global")
    global_.set("offwidth", str(max(width, 640)))
    global_.set("offheight", str(max(height, 480)))
    tree.write(xml_path)


def ant_achieved_subgoal(observation: np.ndarray) -> np.ndarray:
    """
    f_G of AntFourRooms: torso x, y, z (z clipped to ≤ 1) and torso vx, vy (clipped to ±3).

    :param observation: ``observation["observation"]`` = [qpos (15), qvel (14)] of shape ``(..., 29)``
    :return: achieved subgoals of shape ``(..., 5)``
    """
    observation = np.asarray(observation)
    z = np.minimum(observation[..., 2:3], SUBGOAL_MAX_Z)
    speeds = np.clip(observation[..., 15:17], -SUBGOAL_MAX_SPEED, SUBGOAL_MAX_SPEED)
    return np.concatenate([observation[..., 0:2], z, speeds], axis=-1).astype(np.float32)


class AntFourRoomsEnv(mujoco_env.MujocoRenderMixin, AntMazeEnv):
    """
    A quadruped ant in four rooms (x, y in [-8, 8]) connected by one doorway between each pair of adjacent
    rooms. The goal lies in one room, the ant starts in another one. Each action is held for 15 RK4 steps of
    0.02 s (0.3 s); ``AntFourRooms-v1`` truncates after T = 700 actions.

    * ``observation`` (29): the ant's ``qpos`` (15: torso x, y, z, orientation quaternion w, x, y, z, the 8
      hip/ankle angles in the order hip_1, ankle_1, …, hip_4, ankle_4) and ``qvel`` (14: torso linear velocity
      in world coordinates, torso angular velocity, the 8 joint velocities)
    * ``achieved_goal`` (3): torso position x, y, z
    * ``desired_goal`` (3): x, y in [-6, 6] inside a room (|x|, |y| ≥ 1), z ~ U(0.45, 0.55)
    * action (8): motor controls in [-1, 1] (gear 15), in the actuator order of Gymnasium's ant (hip_4,
      ankle_4, hip_1, ankle_1, hip_2, ankle_2, hip_3, ankle_3)
    * reward 0 and ``terminated`` when |Δx| < 0.4, |Δy| < 0.4 and |Δz| < 0.2, else -1
    * subgoal: x, y, z (clipped ≤ 1), vx, vy (clipped ±3); space [-8, 8]² × [0, 1] × [-3, 3]²;
      thresholds 0.4, 0.4, 0.2, 0.8, 0.8

    Geometry as SPEC: walls 1 m high; the central cross has half-lengths 3.5 and thickness 1, stubs of half-length
    0.75 centred at ±7.25 come from the outer walls, leaving doorways 3 m wide (3.5 to 6.5 from the centre).

    Differences to SPEC's (HAC's) ant, all inherited from Gymnasium's ``Ant-v5`` model: joint damping 1 and
    armature 1, geom density 5, hip ranges ±30° and ankle ranges 30°–70°, contact margin 0.01, the torso starting
    at z = 0.75 (with zero controls it settles at ≈ 0.6 within a few steps). SPEC's motor gear 15, RK4 with
    timestep 0.02 and 15 steps per action are applied to that model. Unlike AntMaze, the observation holds x, y
    of the torso, the goal is 3-D, and neither contact forces nor AntMaze's rewards are computed.

    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"``
    :param width: width of rendered frames
    :param height: height of rendered frames
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 3}

    def __init__(self, render_mode: str | None = None, width: int = 480, height: int = 480) -> None:
        ant_xml = os.path.join(os.path.dirname(sys.modules[AntEnv.__module__].__file__ or ""), "assets", "ant.xml")
        # AntMazeEnv.__init__ fixes 4 m cells; SPEC's walls need 0.5 m cells, so build the maze directly.
        MazeEnv.__init__(
            self,
            agent_xml_path=ant_xml,
            reward_type="sparse",
            continuing_task=False,
            reset_target=False,
            maze_map=FOUR_ROOMS_MAP,
            maze_size_scaling=CELL,
            maze_height=WALL_HEIGHT / CELL,
        )
        _finish_model_xml(self.tmp_xml_file_path, FOUR_ROOMS_MAP, width, height)
        try:
            self.ant_env = AntEnv(
                xml_file=self.tmp_xml_file_path,
                frame_skip=FRAME_SKIP,
                exclude_current_positions_from_observation=False,
                include_cfrc_ext_in_observation=False,
                reset_noise_scale=0.0,
            )
        finally:
            os.remove(self.tmp_xml_file_path)  # the compiled model is all we need
        self.frame_skip = FRAME_SKIP
        self.dt = float(self.model.opt.timestep) * FRAME_SKIP
        self.target_site_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, "target")
        self.render_mode = render_mode

        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.model.nu,), dtype=np.float32)
        goal_low = np.array([-ARENA_HALF, -ARENA_HALF, 0.0], dtype=np.float32)
        goal_high = np.array([ARENA_HALF, ARENA_HALF, np.inf], dtype=np.float32)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(-np.inf, np.inf, shape=(self.model.nq + self.model.nv,), dtype=np.float32),
                "achieved_goal": spaces.Box(goal_low, goal_high, dtype=np.float32),
                "desired_goal": spaces.Box(goal_low, goal_high, dtype=np.float32),
            }
        )
        subgoal_high = np.array([ARENA_HALF, ARENA_HALF, SUBGOAL_MAX_Z, SUBGOAL_MAX_SPEED, SUBGOAL_MAX_SPEED])
        subgoal_low = np.array([-ARENA_HALF, -ARENA_HALF, 0.0, -SUBGOAL_MAX_SPEED, -SUBGOAL_MAX_SPEED])
        self.subgoal_spec = SubgoalSpec(
            space=spaces.Box(subgoal_low.astype(np.float32), subgoal_high.astype(np.float32), dtype=np.float32),
            thresholds=SUBGOAL_THRESHOLDS,
            achieved_subgoal_fn=ant_achieved_subgoal,
        )
        self.goal = np.array([ROOM_CENTRE, ROOM_CENTRE, 0.5])
        self.goal_room = 0
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        camera.lookat[:] = [0.0, 0.0, 0.0]
        camera.distance = 23.0
        camera.elevation = -90.0
        camera.azimuth = 90.0
        self._init_rendering(width, height, camera)
        EzPickle.__init__(self, render_mode=render_mode, width=width, height=height)

    # ------------------------------------------------------------------------------------------------ task
    def _get_obs(self) -> dict[str, np.ndarray]:
        qpos = self.data.qpos
        return {
            "observation": np.concatenate([qpos, self.data.qvel]).astype(np.float32),
            "achieved_goal": qpos[:3].astype(np.float32),
            "desired_goal": self.goal.astype(np.float32),
        }

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None
    ) -> np.ndarray | float:
        """
        0 where |Δx| < 0.4, |Δy| < 0.4 and |Δz| < 0.2, else -1.

        :param achieved_goal: shape ``(3,)`` or ``(n, 3)``
        :param desired_goal: same shape
        :param info: unused
        :return: a float for single goals, an array of shape ``(n,)`` for batches
        """
        difference = np.abs(np.asarray(achieved_goal, dtype=np.float64) - np.asarray(desired_goal, dtype=np.float64))
        reward = np.all(difference < GOAL_THRESHOLDS, axis=-1).astype(np.float32) - 1.0
        return float(reward) if reward.ndim == 0 else reward

    def compute_terminated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None) -> bool:
        """
        Terminated on success.

        :param achieved_goal: shape ``(3,)``
        :param desired_goal: shape ``(3,)``
        :param info: unused
        :return: whether the goal is reached
        """
        return bool(self.compute_reward(achieved_goal, desired_goal, info) == 0.0)

    def room_of(self, xy: np.ndarray) -> int:
        """
        Index of the room (quadrant) containing a point.

        :param xy: x, y
        :return: 0 for (+x, +y), then counter-clockwise
        """
        signs = np.where(np.asarray(xy[:2]) >= 0.0, 1.0, -1.0)
        return int(np.flatnonzero(np.all(ROOM_SIGNS == signs, axis=1))[0])

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """
        Draw a goal in one room and start the ant at rest in another one.

        :param seed: seed of ``self.np_random``
        :param options: ``{"goal": (x, y, z)}`` and/or ``{"start": (x, y)}`` set them for this episode
        :return: observation and info
        """
        GoalEnv.reset(self, seed=seed)  # seeds self.np_random and checks the Dict space
        self._clear_shown_subgoal()
        options = options or {}
        if options.get("goal") is not None:
            self.goal = np.asarray(options["goal"], dtype=np.float64).reshape(3).copy()
        else:
            room = int(self.np_random.integers(4))
            xy = ROOM_SIGNS[room] * self.np_random.uniform(GOAL_WALL_MARGIN, GOAL_XY_HIGH, size=2)
            self.goal = np.array([xy[0], xy[1], self.np_random.uniform(*GOAL_Z_RANGE)])
        self.goal_room = self.room_of(self.goal)
        if options.get("start") is not None:
            start = np.asarray(options["start"], dtype=np.float64).reshape(2)
        else:
            other_rooms = [room for room in range(4) if room != self.goal_room]
            start_room = other_rooms[int(self.np_random.integers(3))]
            start = ROOM_SIGNS[start_room] * ROOM_CENTRE + self.np_random.uniform(-START_NOISE, START_NOISE, size=2)
        mujoco.mj_resetData(self.model, self.data)
        qpos = self.ant_env.init_qpos.copy()
        qpos[:2] = start
        self.ant_env.set_state(qpos, np.zeros(self.model.nv))
        self.model.site_pos[self.target_site_id] = self.goal
        observation = self._get_obs()
        return observation, {"is_success": self.compute_terminated(observation["achieved_goal"], self.goal)}

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """
        Hold the motor controls for 15 physics steps.

        :param action: controls in [-1, 1], shape ``(8,)``
        :return: observation, reward, terminated, truncated (always False: T comes from the TimeLimit), info
        """
        self.data.ctrl[:] = action
        mujoco.mj_step(self.model, self.data, nstep=FRAME_SKIP)
        self._tick_shown_subgoal()
        observation = self._get_obs()
        reward = float(self.compute_reward(observation["achieved_goal"], observation["desired_goal"]))
        success = reward == 0.0
        if self.render_mode == "human":
            self.render()
        return observation, reward, success, False, {"is_success": success}

    # ----------------------------------------------------------------------------------------------- rendering
    def _add_scene_extras(self, scene: Any) -> None:
        """
        The goal is the target site, an ellipsoid of the success region; the shown subgoal is a translucent
        ellipsoid of its thresholds at its x, y, z with its vx, vy as an arrow.
        """
        if self._shown_subgoal is None:
            return
        position = self._shown_subgoal[:3].astype(np.float64)
        self._add_geom(
            scene, mujoco.mjtGeom.mjGEOM_ELLIPSOID, SUBGOAL_THRESHOLDS[:3], position, mujoco_env.GHOST_SUBGOAL_RGBA
        )
        velocity = np.array([self._shown_subgoal[3], self._shown_subgoal[4], 0.0])
        arrow_rgba = mujoco_env.GHOST_SUBGOAL_RGBA.copy()
        arrow_rgba[3] = 0.9
        self._add_arrow(scene, position, position + velocity, arrow_rgba, width=0.08)
