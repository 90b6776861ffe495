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


class MomentumGateEnv(gym.Env):
    """
    A cart on a line that cannot brake: ``v += 0.004 · max(a, 0)`` (capped at ``v_max = 0.04``), ``x += v``,
    from rest at ``x = -0.5``. A gate, the zone ``[0.2, 0.3)``, is open only from step ``open_at`` for
    ``open_steps`` steps; entering it while closed wrecks the cart (it stops for good). Accelerating at once
    reaches the gate long before it opens: the cart has to wait, then go. Goals ``U(0.4, 0.6)``, success
    ``|x − g| < 0.05``.

    Observation: ``[x, v / v_max, 2·step/T − 1]``. Subgoal: ``(x, v / v_max)``, thresholds 0.05 and 0.2.

    :param max_steps: T
    :param open_at: first step at which the gate is open
    :param open_steps: number of steps the gate stays open
    """

    metadata: dict[str, Any] = {"render_modes": []}
    v_max = 0.04

    def __init__(self, max_steps: int = 100, open_at: int = 60, open_steps: int = 10) -> None:
        self.max_steps = max_steps
        self.open_at = open_at
        self.open_steps = open_steps
        goal_box = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32),
                "achieved_goal": goal_box,
                "desired_goal": goal_box,
            }
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.subgoal_spec = SubgoalSpec(
            spaces.Box(np.array([-1.0, 0.0]), np.array([1.0, 1.0])), thresholds=[0.05, 0.2], indices=[0, 1]
        )
        self.x, self.v, self.step_count, self.wrecked = -0.5, 0.0, 0, False
        self.goal = np.array([0.5], dtype=np.float32)

    def _observation(self) -> dict[str, np.ndarray]:
        phase = 2.0 * self.step_count / self.max_steps - 1.0
        return {
            "observation": np.array([self.x, self.v / self.v_max, phase], dtype=np.float32),
            "achieved_goal": np.array([self.x], dtype=np.float32),
            "desired_goal": self.goal.copy(),
        }

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        self.x, self.v, self.step_count, self.wrecked = -0.5, 0.0, 0, False
        self.goal = np.array([self.np_random.uniform(0.4, 0.6)], dtype=np.float32)
        return self._observation(), {}

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        self.step_count += 1
        if not self.wrecked:
            self.v = min(self.v + 0.004 * max(float(action[0]), 0.0), self.v_max)
            self.x = min(self.x + self.v, 1.0)
            gate_open = self.open_at <= self.step_count < self.open_at + self.open_steps
            if 0.2 <= self.x < 0.3 and not gate_open:
                self.wrecked, self.v = True, 0.0
        observation = self._observation()
        reward = float(self.compute_reward(observation["achieved_goal"], observation["desired_goal"], {}))
        return observation, reward, reward == 0.0, False, {"is_success": reward == 0.0}

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        distance = np.abs(np.asarray(achieved_goal)[..., 0] - np.asarray(desired_goal)[..., 0])
        return -(distance >= 0.05).astype(np.float32)


def make_momentum_gate_env(max_steps: int = 100, **kwargs: Any) -> gym.Env:
    """A :class:`MomentumGateEnv` with its time limit."""
    return gym.wrappers.TimeLimit(MomentumGateEnv(max_steps=max_steps, **kwargs), max_episode_steps=max_steps)
