"""Small goal-based envs for the algorithm tests: a point that must pass a gate while it is open."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_hits import SubgoalSpec


class GateEnv(gym.Env):
    """
    A point on a line, x ∈ [-1, 1], moved by ``x += 0.1 · a`` (a ∈ [-1, 1]), starting at ``start``. The goal
    ``U(goal_low, goal_high)`` lies behind a gate, the zone ``[gate_x, gate_x + 0.1)``, open only for
    ``open_steps`` steps from step ``open_at``. Entering the closed gate throws the point back to the start, so
    waiting at the gate does not work: the point has to *arrive* while the gate is open. With ``gate=False`` the
    gate is always open (a static reach task).

    Observation: ``[x, 2·step/T − 1]``. Achieved goal ``[x]``; success ``|x − g| < 0.05``.
    Subgoal: ``x`` (threshold 0.05).

    :param gate: whether the gate closes
    :param max_steps: T (the time limit that :func:`make_gate_env` adds)
    :param open_at: first step at which the gate is open
    :param open_steps: number of steps the gate stays open
    :param start: start position
    :param gate_x: lower edge of the gate zone
    :param goal_range: interval of the goal positions
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        gate: bool = True,
        max_steps: int = 40,
        open_at: int = 12,
        open_steps: int = 8,
        start: float = -0.4,
        gate_x: float = 0.2,
        goal_range: tuple[float, float] = (0.45, 0.6),
    ) -> None:
        self.gate = gate
        self.max_steps = max_steps
        self.open_at = open_at
        self.open_steps = open_steps
        self.start = start
        self.gate_x = gate_x
        self.goal_range = goal_range
        box = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32),
                "achieved_goal": box,
                "desired_goal": box,
            }
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.subgoal_spec = SubgoalSpec(spaces.Box(-1.0, 1.0, shape=(1,)), thresholds=[0.05], indices=[0])
        self.x = self.start
        self.step_count = 0
        self.goal = np.array([goal_range[1]], dtype=np.float32)

    def gate_open(self, step: int) -> bool:
        """Whether the gate is open at ``step``."""
        return (not self.gate) or self.open_at <= step < self.open_at + self.open_steps

    def _observation(self) -> dict[str, np.ndarray]:
        x = np.array([self.x], dtype=np.float32)
        phase = 2.0 * self.step_count / self.max_steps - 1.0
        return {
            "observation": np.array([self.x, phase], dtype=np.float32),
            "achieved_goal": x,
            "desired_goal": self.goal.copy(),
        }

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        self.x = self.start
        self.step_count = 0
        self.goal = np.array([self.np_random.uniform(*self.goal_range)], dtype=np.float32)
        return self._observation(), {}

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        self.x = float(np.clip(self.x + 0.1 * float(np.clip(action[0], -1.0, 1.0)), -1.0, 1.0))
        self.step_count += 1
        if self.gate_x <= self.x < self.gate_x + 0.1 and not self.gate_open(self.step_count):
            self.x = self.start
        observation = self._observation()
        reward = float(self.compute_reward(observation["achieved_goal"], observation["desired_goal"], {}))
        success = reward == 0.0
        return observation, reward, success, False, {"is_success": success}

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        distance = np.abs(np.asarray(achieved_goal)[..., 0] - np.asarray(desired_goal)[..., 0])
        return -(distance >= 0.05).astype(np.float32)


def make_gate_env(gate: bool = True, max_steps: int = 40, **kwargs: Any) -> gym.Env:
    """A :class:`GateEnv` with its time limit."""
    return gym.wrappers.TimeLimit(GateEnv(gate=gate, max_steps=max_steps, **kwargs), max_episode_steps=max_steps)
