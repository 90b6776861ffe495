"""Pendulum of the HAC benchmark (SPEC §3.4): swing a torque-limited pendulum up and balance it at rest."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from sb3_hits_envs.core import SubgoalSpec
from sb3_hits_envs.mujoco.mujoco_env import GHOST_GOAL_RGBA, GHOST_SUBGOAL_RGBA, MujocoGoalEnv, wrap_angle

MAX_SPEED = 15.0
"""Angular velocities are clipped to ±MAX_SPEED in goals and subgoals."""
GOAL_THRESHOLDS = np.array([0.1658, 0.6])
"""End-goal and subgoal thresholds (angle ≈ 9.5°, angular velocity), one per component."""
TRAIN_GOAL_HIGH = np.array([np.deg2rad(16.0), 0.6])
"""Training goals are drawn uniformly from ±TRAIN_GOAL_HIGH (angle, angular velocity)."""
POLE_LENGTH = 0.5


def pendulum_achieved_subgoal(observation: np.ndarray) -> np.ndarray:
    """
    f_G of the pendulum: (angle wrapped to [-π, π], angular velocity clipped to ±15) from observations.

    :param observation: ``observation["observation"]`` = [cos θ, sin θ, θ̇] of shape ``(..., 3)``
    :return: achieved subgoals of shape ``(..., 2)``
    """
    observation = np.asarray(observation)
    angle = np.arctan2(observation[..., 1], observation[..., 0])
    speed = np.clip(observation[..., 2], -MAX_SPEED, MAX_SPEED)
    return np.stack([angle, speed], axis=-1).astype(np.float32)


class PendulumHACEnv(MujocoGoalEnv):
    """
    HAC's pendulum: a point mass 1 on a massless pole of length 0.5, hinge damping 0.1, motor torque ±2
    (less than the 4.9 N·m gravity exerts on the horizontal pole, so it has to swing up). Each action is
    held for 10 MuJoCo steps of 2 ms; ``PendulumHAC-v1`` truncates after T = 1000 actions.

    θ = 0 is upright and positive θ tilts the pole towards +x.

    * ``observation`` (3): ``[cos θ, sin θ, θ̇]``
    * ``achieved_goal`` (2): ``[θ wrapped to [-π, π], θ̇ clipped to ±15]``
    * ``desired_goal`` (2): in training θ ~ U(±16°), θ̇ ~ U(±0.6); with ``eval_goal=True`` always (0, 0),
      upright at rest
    * action (1): motor torque in [-2, 2]
    * reward 0 and ``terminated`` when |Δθ| < 0.1658 and |Δθ̇| < 0.6 (Δθ wrapped), else -1
    * subgoal: the same two quantities as the goal, space [-π, π] × [-15, 15], thresholds 0.1658 and 0.6

    :param eval_goal: always use the evaluation goal (0, 0) instead of sampled training goals
    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"``
    :param width: width of rendered frames
    :param height: height of rendered frames
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    def __init__(
        self,
        eval_goal: bool = False,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
    ) -> None:
        super().__init__("pendulum.xml", frame_skip=10, render_mode=render_mode, width=width, height=height)
        self.eval_goal = bool(eval_goal)
        goal_low = np.array([-np.pi, -MAX_SPEED], dtype=np.float32)
        goal_high = -goal_low
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(
                    low=np.array([-1.0, -1.0, -np.inf], dtype=np.float32),
                    high=np.array([1.0, 1.0, np.inf], dtype=np.float32),
                    dtype=np.float32,
                ),
                "achieved_goal": spaces.Box(goal_low, goal_high, dtype=np.float32),
                "desired_goal": spaces.Box(goal_low, goal_high, dtype=np.float32),
            }
        )
        ctrl_range = self.model.actuator_ctrlrange[0].astype(np.float32)
        self.action_space = spaces.Box(low=ctrl_range[:1], high=ctrl_range[1:], dtype=np.float32)
        self.subgoal_spec = SubgoalSpec(
            space=spaces.Box(goal_low, goal_high, dtype=np.float32),
            thresholds=GOAL_THRESHOLDS,
            achieved_subgoal_fn=pendulum_achieved_subgoal,
        )
        self.goal = np.zeros(2)

    def _get_obs(self) -> dict[str, np.ndarray]:
        angle = float(self.data.qpos[0])
        speed = float(self.data.qvel[0])
        return {
            "observation": np.array([np.cos(angle), np.sin(angle), speed], dtype=np.float32),
            "achieved_goal": np.array([wrap_angle(angle), min(max(speed, -MAX_SPEED), MAX_SPEED)], dtype=np.float32),
            "desired_goal": self.goal.astype(np.float32),
        }

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None
    ) -> np.ndarray | float:
        """
        0 where both components are within their thresholds (angle difference wrapped), else -1.

        :param achieved_goal: shape ``(2,)`` or ``(n, 2)``
        :param desired_goal: same shape
        :param info: unused
        :return: a float for single goals, an array of shape ``(n,)`` for batches
        """
        difference = np.abs(np.asarray(achieved_goal, dtype=np.float64) - np.asarray(desired_goal, dtype=np.float64))
        angle_difference = np.abs(wrap_angle(difference[..., 0]))
        success = (angle_difference < GOAL_THRESHOLDS[0]) & (difference[..., 1] < GOAL_THRESHOLDS[1])
        reward = success.astype(np.float32) - 1.0
        return float(reward) if reward.ndim == 0 else reward

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """
        Start away from upright, nearly at rest, with a new goal.

        :param seed: seed of ``self.np_random``
        :param options: ``{"goal": (θ, θ̇)}`` sets the goal of this episode
        :return: observation and info
        """
        super().reset(seed=seed)
        self._clear_shown_subgoal()
        angle = self.np_random.uniform(np.pi / 4.0, 7.0 * np.pi / 4.0)
        speed = self.np_random.uniform(-0.05, 0.05)
        self._set_state(np.array([angle]), np.array([speed]))
        if options is not None and options.get("goal") is not None:
            self.goal = np.asarray(options["goal"], dtype=np.float64).reshape(2).copy()
        elif self.eval_goal:
            self.goal = np.zeros(2)
        else:
            self.goal = self.np_random.uniform(-TRAIN_GOAL_HIGH, TRAIN_GOAL_HIGH)
        observation = self._get_obs()
        return observation, {"is_success": bool(self.compute_reward(observation["achieved_goal"], self.goal) == 0.0)}

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """
        Apply the torque for 10 physics steps.

        :param action: torque, shape ``(1,)``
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
        """Ghost poles at the desired goal (green) and the shown subgoal (orange, with a velocity arrow)."""
        self._add_ghost(scene, self.goal[:1], GHOST_GOAL_RGBA)
        if self._shown_subgoal is None:
            return
        angle, speed = float(self._shown_subgoal[0]), float(self._shown_subgoal[1])
        self._add_ghost(scene, np.array([angle]), GHOST_SUBGOAL_RGBA)
        # Subgoal velocity as a tangential arrow at the ghost's tip, its length proportional to θ̇.
        tip = POLE_LENGTH * np.array([np.sin(angle), 0.0, np.cos(angle)])
        tangent = np.array([np.cos(angle), 0.0, -np.sin(angle)])
        arrow_rgba = GHOST_SUBGOAL_RGBA.copy()
        arrow_rgba[3] = 0.8
        self._add_arrow(scene, tip, tip + 0.06 * speed * tangent, arrow_rgba)
