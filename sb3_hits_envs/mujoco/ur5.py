"""UR5 reacher of the HAC benchmark (SPEC §3.4): bring the first three joints of a UR5 arm to goal angles."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from sb3_hits_envs.core import SubgoalSpec
from sb3_hits_envs.mujoco.mujoco_env import GHOST_GOAL_RGBA, GHOST_SUBGOAL_RGBA, MujocoGoalEnv, wrap_angle

ANGLE_THRESHOLD = float(np.deg2rad(10.0))
"""End-goal and subgoal threshold of each joint angle (10°)."""
SPEED_THRESHOLD = 2.0
"""Subgoal threshold of each joint velocity."""
MAX_SPEED = 4.0
"""Joint velocities are clipped to ±MAX_SPEED in subgoals."""
GOAL_LOW = np.array([-np.pi, -np.pi / 4.0, -np.pi / 4.0])
GOAL_HIGH = np.array([np.pi, 0.0, np.pi / 4.0])
"""Goal joint angles (pan, lift, elbow) are drawn uniformly from [GOAL_LOW, GOAL_HIGH], then screened by
:func:`ur5_goal_is_feasible`."""
SHOULDER_HEIGHT = 0.089159
UPPER_ARM_LENGTH = 0.425
FOREARM_LENGTH = 0.39225
MIN_GOAL_PAN = np.pi / 4.0
MIN_GOAL_ELBOW_HEIGHT = 0.05
MIN_GOAL_WRIST_HEIGHT = 0.15
"""HAC's UR5 task keeps only goals that turn the arm more than π/4 away from +x and hold the elbow joint
above 0.05 m and the wrist above 0.15 m."""
INITIAL_LIFT = 0.0032
INITIAL_ELBOW = -0.128


def ur5_achieved_subgoal(observation: np.ndarray) -> np.ndarray:
    """
    f_G of the UR5 reacher: the 3 joint angles wrapped to [-π, π) and the 3 joint velocities clipped to ±4.

    :param observation: ``observation["observation"]`` = [qpos (3), qvel (3)] of shape ``(..., 6)``
    :return: achieved subgoals of shape ``(..., 6)``
    """
    observation = np.asarray(observation)
    angles = wrap_angle(observation[..., :3])
    speeds = np.clip(observation[..., 3:6], -MAX_SPEED, MAX_SPEED)
    return np.concatenate([angles, speeds], axis=-1).astype(np.float32)


def ur5_joint_heights(goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """
    Heights of the elbow joint and the wrist for joint angles (pan, lift, elbow): the pan does not change them.

    :param goal: joint angles of shape ``(..., 3)``
    :return: elbow heights and wrist heights, each of shape ``(...)``
    """
    goal = np.asarray(goal, dtype=np.float64)
    lift, elbow = goal[..., 1], goal[..., 2]
    elbow_height = SHOULDER_HEIGHT - UPPER_ARM_LENGTH * np.sin(lift)
    return elbow_height, elbow_height - FOREARM_LENGTH * np.sin(lift + elbow)


def ur5_goal_is_feasible(goal: np.ndarray) -> np.ndarray:
    """
    Whether goal joint angles belong to HAC's UR5 task: ``|pan| > π/4``, elbow above 0.05 m, wrist above 0.15 m.

    :param goal: joint angles of shape ``(..., 3)``
    :return: booleans of shape ``(...)``
    """
    elbow_height, wrist_height = ur5_joint_heights(goal)
    pan_clear = np.abs(np.asarray(goal)[..., 0]) > MIN_GOAL_PAN
    return pan_clear & (elbow_height > MIN_GOAL_ELBOW_HEIGHT) & (wrist_height > MIN_GOAL_WRIST_HEIGHT)


class UR5ReacherEnv(MujocoGoalEnv):
    """
    HAC's UR5 reacher: the shoulder pan, shoulder lift and elbow joints of a UR5 (link masses 3.7, 8.393,
    2.275; joint damping 10), each driven by a velocity servo with force ``10·ctrl - 10·q̇`` limited to ±150.
    Each action is held for 15 MuJoCo steps of 2 ms; ``UR5Reacher-v1`` truncates after T = 600 actions.

    At zero angles the arm points horizontally along +x; negative shoulder-lift angles raise the upper arm. The
    links collide with the floor and with each other, so the arm rests on the floor when it sags and cannot spin
    its elbow through it.

    * ``observation`` (6): ``[q_pan, q_lift, q_elbow, q̇_pan, q̇_lift, q̇_elbow]`` (raw joint positions,
      not wrapped, and velocities)
    * ``achieved_goal`` (3): the joint angles wrapped to [-π, π)
    * ``desired_goal`` (3): drawn from [-π, π] × [-π/4, 0] × [-π/4, π/4], redrawn until
      :func:`ur5_goal_is_feasible` (pan beyond ±π/4, elbow above 0.05 m, wrist above 0.15 m)
    * action (3): servo controls in [-3.15, 3.15] × [-5, 5] × [-3.15, 3.15]
    * reward 0 and ``terminated`` when every angle is within 10° of the goal (differences wrapped), else -1
    * subgoal: 3 wrapped angles and 3 velocities clipped to ±4, space [-π, π]³ × [-4, 4]³, thresholds 10°
      (0.1745) per angle and 2.0 per velocity

    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"``
    :param width: width of rendered frames
    :param height: height of rendered frames
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 33}

    def __init__(self, render_mode: str | None = None, width: int = 480, height: int = 480) -> None:
        super().__init__("ur5_reacher.xml", frame_skip=15, render_mode=render_mode, width=width, height=height)
        goal_high = np.full(3, np.pi, dtype=np.float32)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(-np.inf, np.inf, shape=(6,), dtype=np.float32),
                "achieved_goal": spaces.Box(-goal_high, goal_high, dtype=np.float32),
                "desired_goal": spaces.Box(-goal_high, goal_high, dtype=np.float32),
            }
        )
        ctrl_range = self.model.actuator_ctrlrange.astype(np.float32)
        self.action_space = spaces.Box(low=ctrl_range[:, 0], high=ctrl_range[:, 1], dtype=np.float32)
        subgoal_high = np.array([np.pi] * 3 + [MAX_SPEED] * 3, dtype=np.float32)
        self.subgoal_spec = SubgoalSpec(
            space=spaces.Box(-subgoal_high, subgoal_high, dtype=np.float32),
            thresholds=[ANGLE_THRESHOLD] * 3 + [SPEED_THRESHOLD] * 3,
            achieved_subgoal_fn=ur5_achieved_subgoal,
        )
        self.goal = np.zeros(3)

    def _get_obs(self) -> dict[str, np.ndarray]:
        qpos = self.data.qpos
        return {
            "observation": np.concatenate([qpos, self.data.qvel]).astype(np.float32),
            "achieved_goal": wrap_angle(qpos).astype(np.float32),
            "desired_goal": self.goal.astype(np.float32),
        }

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None
    ) -> np.ndarray | float:
        """
        0 where every joint angle is within 10° of the goal (differences wrapped), else -1.

        :param achieved_goal: shape ``(3,)`` or ``(n, 3)``
        :param desired_goal: same shape
        :param info: unused
        :return: a float for single goals, an array of shape ``(n,)`` for batches
        """
        difference = wrap_angle(
            np.asarray(achieved_goal, dtype=np.float64) - np.asarray(desired_goal, dtype=np.float64)
        )
        success = np.all(np.abs(difference) < ANGLE_THRESHOLD, axis=-1)
        reward = success.astype(np.float32) - 1.0
        return float(reward) if reward.ndim == 0 else reward

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """
        Start at rest near the horizontal pose with a random pan angle, and draw a goal.

        :param seed: seed of ``self.np_random``
        :param options: ``{"goal": (pan, lift, elbow)}`` sets the goal of this episode
        :return: observation and info
        """
        super().reset(seed=seed)
        self._clear_shown_subgoal()
        pan = self.np_random.uniform(-np.pi / 8.0, np.pi / 8.0)
        self._set_state(np.array([pan, INITIAL_LIFT, INITIAL_ELBOW]), np.zeros(3))
        if options is not None and options.get("goal") is not None:
            self.goal = np.asarray(options["goal"], dtype=np.float64).reshape(3).copy()
        else:
            self.goal = self._sample_goal()
        observation = self._get_obs()
        return observation, {"is_success": bool(self.compute_reward(observation["achieved_goal"], self.goal) == 0.0)}

    def _sample_goal(self) -> np.ndarray:
        """Draw goals from the box until one is feasible (about 60% are)."""
        while True:
            goal = self.np_random.uniform(GOAL_LOW, GOAL_HIGH)
            if ur5_goal_is_feasible(goal):
                return goal

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """
        Hold the servo controls for 15 physics steps.

        :param action: controls, shape ``(3,)``
        :return: observation, reward, terminated, truncated (always False: T comes from the TimeLimit), info
        """
        self._simulate(action)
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
        Ghost arms at the desired goal (green) and at the shown subgoal's angles (orange); the subgoal's joint
        velocities are drawn as the wrist velocity they imply, an arrow at the ghost's wrist.
        """
        self._add_ghost(scene, self.goal, GHOST_GOAL_RGBA)
        if self._shown_subgoal is None:
            return
        self._add_ghost(scene, self._shown_subgoal[:3], GHOST_SUBGOAL_RGBA)
        wrist, jacobian = self._ghost_geom_jacobian("wrist")
        arrow_rgba = GHOST_SUBGOAL_RGBA.copy()
        arrow_rgba[3] = 0.8
        self._add_arrow(scene, wrist, wrist + 0.5 * jacobian @ self._shown_subgoal[3:6], arrow_rgba, width=0.012)
