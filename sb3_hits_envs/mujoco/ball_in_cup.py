"""
Ball in cup (SPEC §3.4): dm_control's ``ball_in_cup``/``catch`` task as a goal-based Gymnasium env with a return
objective. Swing the ball on its string up into the cup and keep it there.
"""

from __future__ import annotations

# Imported first: it picks MuJoCo's headless OpenGL backend before dm_control imports mujoco.
from sb3_hits_envs.mujoco import mujoco_env  # isort: skip

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from dm_control import suite
from gymnasium import spaces

from sb3_hits_envs.core import SubgoalSpec

CUP_INDICES = (0, 1, 4, 5)
"""Entries of the observation that describe the cup: x, z, vx, vz (the lower level sees only these)."""
SUBGOAL_LOW = np.array([-0.25, -0.28, -3.0, -3.0], dtype=np.float32)
SUBGOAL_HIGH = np.array([0.25, 0.189, 3.0, 3.0], dtype=np.float32)
DEFAULT_SUBGOAL_THRESHOLDS = (0.025, 0.025, 0.25, 0.25)
"""Not given by SPEC: one ball radius for the cup's position, 0.25 m/s for its velocity."""
GHOST_RGBA = np.array([0.3, 0.8, 1.0, 0.4], dtype=np.float32)
"""The subgoal's ghost cup is light blue: dm_control's cup is already orange."""


class BallInCupEnv(mujoco_env.MujocoRenderMixin, gym.Env):
    """
    dm_control's ball-in-cup "catch" task: a cup on a planar mount actuated in x and z (motors gear 5, springs
    and dampers on the slide joints), a ball tied to the cup by a 0.3 m string. Each action is held for
    dm_control's 10 physics steps of 2 ms (0.02 s); ``BallInCup-v1`` truncates after 1000 actions (20 s), as
    dm_control's time limit. The env never terminates.

    The physics, the model, the episode initialisation (ball placed at random, free of collisions) and the
    stepping come from dm_control's own task; this class only calls them and translates the interface.

    * ``observation`` (8): dm_control's ``position`` then ``velocity``:
      ``[cup x, cup z, ball x, ball z, cup vx, cup vz, ball vx, ball vz]``
    * ``achieved_goal`` (2): the ball's position relative to the cup's target region (x, z)
    * ``desired_goal`` (2): always (0, 0)
    * action (2): cup motor controls in [-1, 1] (x, z)
    * reward: dm_control's, **1.0 while the ball is in the cup, else 0.0** (|Δx|, |Δz| < 0.05 - 0.025). The
      objective is the return, so the package convention of 0 / -1 rewards and termination on success does not
      apply here; ``info["is_success"]`` tells whether the ball is in the cup at this step.
    * subgoal: the cup's x, z, vx, vz (indices 0, 1, 4, 5), space [-0.25, 0.25] × [-0.28, 0.189] × [-3, 3]²,
      one threshold per dimension (default 0.025, 0.025, 0.25, 0.25; SPEC gives none); the lower level observes
      only these four entries.

    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"``
    :param width: width of rendered frames
    :param height: height of rendered frames
    :param subgoal_thresholds: thresholds of the cup's x, z, vx, vz
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 50}
    # The paper reports the return (the steps with the ball in the cup), as for every `return_objective` env.
    objective = "return"

    def __init__(
        self,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        subgoal_thresholds: Sequence[float] = DEFAULT_SUBGOAL_THRESHOLDS,
    ) -> None:
        # dm_control's time limit is left to Gymnasium's TimeLimit (registered T = 1000).
        self._dm_env = suite.load("ball_in_cup", "catch", task_kwargs={"random": 0, "time_limit": float("inf")})
        self._physics = self._dm_env.physics
        self._task = self._dm_env.task
        self._n_sub_steps = round(self._dm_env.control_timestep() / self._physics.timestep())
        self.model = self._physics.model.ptr
        self.data = self._physics.data.ptr
        self.dt = float(self.model.opt.timestep) * self._n_sub_steps
        self.render_mode = render_mode

        self._target_site = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, "target")
        self._ball_body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "ball")
        ball_geom = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "ball")
        # dm_control's in_target: inside the target box shrunk by the ball's radius, in x and z.
        self._in_cup_half_size = (
            self.model.site_size[self._target_site][[0, 2]] - self.model.geom_size[ball_geom][0]
        ).astype(np.float64)

        spec = self._dm_env.action_spec()
        self.action_space = spaces.Box(
            spec.minimum.astype(np.float32), spec.maximum.astype(np.float32), dtype=np.float32
        )
        goal_bound = np.ones(2, dtype=np.float32)  # the string keeps the ball within ≈ 0.36 m of the target
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(-np.inf, np.inf, shape=(8,), dtype=np.float32),
                "achieved_goal": spaces.Box(-goal_bound, goal_bound, dtype=np.float32),
                "desired_goal": spaces.Box(-goal_bound, goal_bound, dtype=np.float32),
            }
        )
        # Not a goal env: the objective is the return (reward 1 while the ball is in the cup), see sb3_hits.
        self.return_objective = True
        self.subgoal_spec = SubgoalSpec(
            space=spaces.Box(SUBGOAL_LOW, SUBGOAL_HIGH, dtype=np.float32),
            thresholds=np.asarray(subgoal_thresholds, dtype=np.float64),
            indices=CUP_INDICES,
            low_observation_indices=CUP_INDICES,
        )
        self._desired_goal = np.zeros(2, dtype=np.float32)

        self._init_rendering(width, height, "cam0")
        cup_body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "cup")
        self._ghost_geom_ids = np.flatnonzero(self.model.geom_bodyid == cup_body)  # the subgoal moves only the cup

    def _get_obs(self) -> dict[str, np.ndarray]:
        ball_to_cup = self.data.xpos[self._ball_body][[0, 2]] - self.data.site_xpos[self._target_site][[0, 2]]
        return {
            "observation": np.concatenate([self.data.qpos, self.data.qvel]).astype(np.float32),
            "achieved_goal": ball_to_cup.astype(np.float32),
            "desired_goal": self._desired_goal.copy(),
        }

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None
    ) -> np.ndarray | float:
        """
        dm_control's reward: 1 where the ball is in the cup, else 0.

        :param achieved_goal: ball position relative to the cup's target, shape ``(2,)`` or ``(n, 2)``
        :param desired_goal: same shape (always zeros in episodes)
        :param info: unused
        :return: a float for single goals, an array of shape ``(n,)`` for batches
        """
        difference = np.abs(np.asarray(achieved_goal, dtype=np.float64) - np.asarray(desired_goal, dtype=np.float64))
        reward = np.all(difference < self._in_cup_half_size, axis=-1).astype(np.float32)
        return float(reward) if reward.ndim == 0 else reward

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """
        dm_control's episode start: cup at rest in the middle, the ball at a random collision-free position.

        :param seed: seed of ``self.np_random``, which seeds dm_control's task for this episode
        :param options: unused
        :return: observation and info
        """
        super().reset(seed=seed)
        self._clear_shown_subgoal()
        # dm_control draws the ball's start from the task's RandomState; derive it from self.np_random.
        self._task._random = np.random.RandomState(int(self.np_random.integers(2**31 - 1)))
        self._dm_env.reset()
        observation = self._get_obs()
        in_cup = self.compute_reward(observation["achieved_goal"], observation["desired_goal"]) == 1.0
        return observation, {"is_success": bool(in_cup)}

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """
        One control step of dm_control's task (its before/after-step hooks around 10 physics steps).

        :param action: cup motor controls, shape ``(2,)``
        :return: observation, reward (1 in the cup, else 0), terminated (always False), truncated (always False:
            T comes from the TimeLimit), info
        """
        self._task.before_step(np.asarray(action, dtype=np.float64), self._physics)
        self._physics.step(self._n_sub_steps)  # keeps positions and site frames up to date, as dm_control does
        self._task.after_step(self._physics)
        self._tick_shown_subgoal()
        observation = self._get_obs()
        reward = float(self.compute_reward(observation["achieved_goal"], observation["desired_goal"]))
        if self.render_mode == "human":
            self.render()
        return observation, reward, False, False, {"is_success": reward == 1.0}

    # ----------------------------------------------------------------------------------------------- rendering
    def _add_scene_extras(self, scene: Any) -> None:
        """The shown subgoal: a translucent cup at its x, z with its velocity as an arrow."""
        if self._shown_subgoal is None:
            return
        qpos = self.data.qpos.copy()
        qpos[:2] = self._shown_subgoal[:2]
        self._add_ghost(scene, qpos, GHOST_RGBA)
        assert self._ghost_data is not None
        cup_bottom = self._ghost_data.site_xpos[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, "cup")]
        velocity = np.array([self._shown_subgoal[2], 0.0, self._shown_subgoal[3]])
        arrow_rgba = GHOST_RGBA.copy()
        arrow_rgba[3] = 0.9
        self._add_arrow(scene, cup_bottom, cup_bottom + 0.1 * velocity, arrow_rgba, width=0.006)
