"""
Dynamic tasks that nobody tuned HiTS for: test beds for the defaults a user gets on an env of their own.

Each is a goal-based Gymnasium env of the kind the guide "Using HiTS on your own env" describes, with sparse
``-1 / 0`` rewards, ``terminated`` on success and a ``SubgoalSpec`` over position and velocity:

- ``DoorTiming-v0``: a point with momentum must pass a door that opens for 10 steps at a random time, then reach
  the goal behind it; time and the opening time are observed (the defaults were chosen on this one);
- ``PeriodicGate-v0``: the same point and a gate that opens 10 of every 40 steps from a random phase; the gate's
  phase is observed, time is not;
- ``MovingWindow-v0``: a point with momentum in the plane must cross a wall through a window that slides back and
  forth; the window's position and velocity are observed, time is not;
- ``BrakeReach-v0``: the point must come to rest at a goal: momentum, and no timing at all.

The last three were kept out of the choice of the defaults. Importing this module registers the four ids.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_hits_envs.core import SubgoalSpec

# The point: slow to accelerate and to brake (15 steps from rest to full speed).
ACCELERATION = 0.002
V_MAX = 0.03
GOAL_THRESHOLD = 0.05


class _PointEnv(gym.Env):
    """
    A point with momentum on the line ``[-1, 1]``: ``v ← clip(v + 0.002·a, ±0.03)``, ``x ← x + v``, from rest at
    ``x = -0.8``; goals ``U(0.4, 0.8)``, success ``|x − g| < 0.05``. Running into the barrier ``[0, 0.05)`` while it
    is closed wrecks the point (it stays where it is). Subclasses say when the barrier is closed (``_blocked``)
    and add to the observation (``_extra_observation``).

    :param max_steps: T, the steps of an episode (also registered as the time limit)
    """

    start = -0.8
    barrier = (0.0, 0.05)  # the zone the obstacle blocks while it is closed

    def __init__(self, max_steps: int = 150) -> None:
        self.max_steps = max_steps
        self.x, self.v, self.step_count, self.goal, self.wrecked = self.start, 0.0, 0, 0.6, False
        n_extra = len(self._extra_observation())
        goal_box = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(-1.0, 1.0, shape=(2 + n_extra,), dtype=np.float32),
                "achieved_goal": goal_box,
                "desired_goal": goal_box,
            }
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        # What a user would choose: subgoals are position and scaled velocity.
        self.subgoal_spec = SubgoalSpec(
            spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32), thresholds=[0.05, 0.2], indices=[0, 1]
        )

    def _extra_observation(self) -> list[float]:
        return []

    def _blocked(self) -> bool:
        return False

    def _reset_task(self) -> None:
        self.goal = float(self.np_random.uniform(0.4, 0.8))

    def _observation(self) -> dict[str, np.ndarray]:
        state = [self.x, self.v / V_MAX, *self._extra_observation()]
        return {
            "observation": np.clip(np.array(state, dtype=np.float32), -1.0, 1.0),
            "achieved_goal": np.array([self.x], dtype=np.float32),
            "desired_goal": np.array([self.goal], dtype=np.float32),
        }

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        self.x, self.v, self.step_count, self.wrecked = self.start, 0.0, 0, False
        self._reset_task()
        return self._observation(), {}

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        self.step_count += 1
        if not self.wrecked:
            self.v = float(np.clip(self.v + ACCELERATION * float(np.clip(action[0], -1.0, 1.0)), -V_MAX, V_MAX))
            previous_x, self.x = self.x, float(np.clip(self.x + self.v, -1.0, 1.0))
            low, high = self.barrier
            # Running into the closed barrier wrecks the point in front of it, for the rest of the episode.
            if self._blocked() and (low <= self.x < high or (previous_x < low) != (self.x < low)):
                self.x, self.v, self.wrecked = (low - 1e-3 if previous_x < low else high + 1e-3), 0.0, True
        observation = self._observation()
        reward = float(self.compute_reward(observation["achieved_goal"], observation["desired_goal"], {}))
        return observation, reward, reward == 0.0, False, {"is_success": reward == 0.0}

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        distance = np.abs(np.asarray(achieved_goal)[..., 0] - np.asarray(desired_goal)[..., 0])
        return -(distance >= GOAL_THRESHOLD).astype(np.float32)


class DoorTimingEnv(_PointEnv):
    """
    The door at ``[0, 0.05)`` opens for ``open_steps`` steps from a step drawn uniformly from
    ``[25, 100]``. Observation: ``[x, v / v_max, 2·t/T − 1, 2·t_open/T − 1]``. T = 150.

    :param max_steps: T
    :param open_steps: how long the door stays open
    """

    def __init__(self, max_steps: int = 150, open_steps: int = 10) -> None:
        self.open_steps = open_steps
        self.opens_at = 60
        super().__init__(max_steps)

    def _reset_task(self) -> None:
        super()._reset_task()
        self.opens_at = int(self.np_random.integers(25, 101))

    def _extra_observation(self) -> list[float]:
        return [2.0 * self.step_count / self.max_steps - 1.0, 2.0 * self.opens_at / self.max_steps - 1.0]

    def _blocked(self) -> bool:
        return not self.opens_at <= self.step_count < self.opens_at + self.open_steps


class PeriodicGateEnv(_PointEnv):
    """
    The gate at ``[0, 0.05)`` is open for ``open_steps`` of every ``period`` steps, from a random phase.
    Observation: ``[x, v / v_max, sin φ, cos φ]`` with φ the gate's phase; time itself is not observed. T = 150.

    :param max_steps: T
    :param period: steps of one gate cycle
    :param open_steps: the open steps at the start of each cycle
    """

    def __init__(self, max_steps: int = 150, period: int = 40, open_steps: int = 10) -> None:
        self.period = period
        self.open_steps = open_steps
        self.offset = 0
        super().__init__(max_steps)

    def _cycle_step(self) -> int:
        return (self.step_count + self.offset) % self.period

    def _reset_task(self) -> None:
        super()._reset_task()
        self.offset = int(self.np_random.integers(self.period))

    def _extra_observation(self) -> list[float]:
        phase = 2.0 * np.pi * self._cycle_step() / self.period
        return [float(np.sin(phase)), float(np.cos(phase))]

    def _blocked(self) -> bool:
        return self._cycle_step() >= self.open_steps


class BrakeReachEnv(_PointEnv):
    """
    Come to rest at a goal ``U(-0.5, 0.9)``: success needs ``|x − g| < 0.05`` and ``|v| < 0.2·v_max``, so the
    goal holds the velocity too (``(g, 0)``). Observation: ``[x, v / v_max]``. T = 100. No obstacle, no timing.

    :param max_steps: T
    """

    def __init__(self, max_steps: int = 100) -> None:
        super().__init__(max_steps)
        goal_box = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Dict(
            {"observation": self.observation_space["observation"], "achieved_goal": goal_box, "desired_goal": goal_box}
        )

    def _reset_task(self) -> None:
        self.goal = float(self.np_random.uniform(-0.5, 0.9))

    def _observation(self) -> dict[str, np.ndarray]:
        observation = super()._observation()
        observation["achieved_goal"] = observation["observation"][:2].copy()
        observation["desired_goal"] = np.array([self.goal, 0.0], dtype=np.float32)
        return observation

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        achieved, desired = np.asarray(achieved_goal), np.asarray(desired_goal)
        at_goal = np.abs(achieved[..., 0] - desired[..., 0]) < GOAL_THRESHOLD
        at_rest = np.abs(achieved[..., 1] - desired[..., 1]) < 0.2
        return -(~(at_goal & at_rest)).astype(np.float32)


class MovingWindowEnv(gym.Env):
    """
    A point with momentum in ``[-1, 1]²`` (per axis as the line's point) starts at ``(0, -0.8)`` and must reach a
    goal in the upper half, ``x ~ U(-0.5, 0.5)``, ``y ~ U(0.4, 0.8)``, success within 0.08. A wall at
    ``y ∈ [0, 0.05)`` has a window of half-width 0.1 whose centre slides as ``0.5·sin(2π·t/60 + φ)``, φ random;
    hitting the wall stops the point's vertical motion in front of it. Observation:
    ``[x, y, vx / v_max, vy / v_max, c, ċ / ċ_max]`` with ``c`` the window's centre. Subgoal: position and
    velocity, thresholds 0.05 and 0.2. T = 150.

    :param max_steps: T
    :param period: steps of one window cycle
    """

    half_width = 0.1
    amplitude = 0.5
    wall = (0.0, 0.05)

    def __init__(self, max_steps: int = 150, period: int = 60) -> None:
        self.max_steps = max_steps
        self.period = period
        goal_box = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(-1.0, 1.0, shape=(6,), dtype=np.float32),
                "achieved_goal": goal_box,
                "desired_goal": goal_box,
            }
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.subgoal_spec = SubgoalSpec(
            spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32),
            thresholds=[0.05, 0.2],
            groups=[[0, 1], [2, 3]],
            indices=[0, 1, 2, 3],
        )
        self.position, self.velocity = np.array([0.0, -0.8]), np.zeros(2)
        self.step_count, self.phase, self.goal = 0, 0.0, np.array([0.0, 0.6])

    def _window_centre(self, step: int) -> float:
        return self.amplitude * float(np.sin(2.0 * np.pi * step / self.period + self.phase))

    def _observation(self) -> dict[str, np.ndarray]:
        centre = self._window_centre(self.step_count)
        centre_speed = (self._window_centre(self.step_count + 1) - centre) / (
            2.0 * np.pi * self.amplitude / self.period
        )
        state = [*self.position, *(self.velocity / V_MAX), centre, centre_speed]
        return {
            "observation": np.clip(np.array(state, dtype=np.float32), -1.0, 1.0),
            "achieved_goal": self.position.astype(np.float32),
            "desired_goal": self.goal.astype(np.float32),
        }

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        self.position, self.velocity, self.step_count = np.array([0.0, -0.8]), np.zeros(2), 0
        self.phase = float(self.np_random.uniform(0.0, 2.0 * np.pi))
        self.goal = np.array([self.np_random.uniform(-0.5, 0.5), self.np_random.uniform(0.4, 0.8)])
        return self._observation(), {}

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        self.step_count += 1
        acceleration = ACCELERATION * np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        self.velocity = np.clip(self.velocity + acceleration, -V_MAX, V_MAX)
        previous_y = self.position[1]
        self.position = np.clip(self.position + self.velocity, -1.0, 1.0)
        low, high = self.wall
        y = self.position[1]
        in_window = abs(self.position[0] - self._window_centre(self.step_count)) < self.half_width
        if not in_window and (low <= y < high or (previous_y < low) != (y < low)):
            self.position[1], self.velocity[1] = (low - 1e-3 if previous_y < low else high + 1e-3), 0.0
        observation = self._observation()
        reward = float(self.compute_reward(observation["achieved_goal"], observation["desired_goal"], {}))
        return observation, reward, reward == 0.0, False, {"is_success": reward == 0.0}

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        distance = np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)
        return -(distance >= 0.08).astype(np.float32)


TASKS: dict[str, tuple[type[gym.Env], int]] = {
    "DoorTiming-v0": (DoorTimingEnv, 150),
    "PeriodicGate-v0": (PeriodicGateEnv, 150),
    "MovingWindow-v0": (MovingWindowEnv, 150),
    "BrakeReach-v0": (BrakeReachEnv, 100),
}
# The defaults were chosen on this task; the others were kept out of that choice.
TUNING_TASKS = ("DoorTiming-v0",)


def register_tasks() -> None:
    """Register the tasks with Gymnasium (idempotent)."""
    for env_id, (env_class, max_steps) in TASKS.items():
        if env_id not in gym.registry:
            gym.register(env_id, entry_point=env_class, max_episode_steps=max_steps, kwargs={"max_steps": max_steps})


register_tasks()
