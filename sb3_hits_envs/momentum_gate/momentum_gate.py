"""MomentumGate: a small dynamic task that trains in minutes, for the quick start and learning tests."""

from __future__ import annotations

import importlib.util
import pathlib
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_hits_envs.core import SubgoalRenderMixin, SubgoalSpec


class MomentumGateEnv(SubgoalRenderMixin, gym.Env):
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

    metadata: dict[str, Any] = {"render_modes": ["rgb_array", "human"], "render_fps": 30}
    v_max = 0.04

    def __init__(
        self, max_steps: int = 100, open_at: int = 60, open_steps: int = 10, render_mode: str | None = None
    ) -> None:
        self.render_mode = render_mode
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
            spaces.Box(np.array([-1.0, 0.0], dtype=np.float32), np.array([1.0, 1.0], dtype=np.float32)),
            thresholds=[0.05, 0.2],
            indices=[0, 1],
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
        self._clear_shown_subgoal()
        return self._observation(), {}

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        self.step_count += 1
        self._tick_shown_subgoal()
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

    def gate_open(self) -> bool:
        """Whether the gate is open at the current step."""
        return self.open_at <= self.step_count < self.open_at + self.open_steps

    def render(self) -> np.ndarray | None:
        """Draw the track, the gate (green when open), the goal, the cart and the shown timed subgoal."""
        frame = np.full((80, 400, 3), 255, dtype=np.uint8)

        def column(x: float) -> int:
            return int(np.clip((x + 1.0) / 2.0 * 399, 0, 399))

        frame[50:53, :] = 90  # the track
        frame[20:50, column(0.2) : column(0.3)] = (60, 180, 60) if self.gate_open() else (200, 60, 60)
        frame[30:50, column(self.goal[0] - 0.05) : column(self.goal[0] + 0.05)] = (250, 210, 60)
        if self._shown_subgoal is not None:
            ghost = column(float(self._shown_subgoal[0]))
            frame[36:48, max(ghost - 5, 0) : ghost + 5] = (170, 170, 250)
            if self._shown_subgoal_time_left is not None:
                bar = int(np.clip(self._shown_subgoal_time_left, 0, 100) * 3)
                frame[5:10, 5 : 5 + bar] = (120, 120, 240)
        cart = column(self.x)
        frame[38:50, max(cart - 6, 0) : cart + 6] = (40, 40, 40) if not self.wrecked else (140, 0, 0)
        if self.render_mode == "human":
            import matplotlib.pyplot as plt

            plt.imshow(frame)
            plt.pause(1.0 / self.metadata["render_fps"])
            return None
        return frame


# Keys of an rl-zoo entry that are the zoo's, not the algorithm's.
_ZOO_KEYS = (
    "n_timesteps",
    "policy",
    "n_envs",
    "normalize",
    "normalize_kwargs",
    "env_wrapper",
    "frame_stack",
    "callback",
)


def hits_kwargs() -> dict[str, Any]:
    """
    HiTS settings that solve MomentumGate-v1 within ~1e4 steps (seed 0: tests/test_learning.py,
    examples/quickstart.py): the env's entry of the package's ``rl_zoo_hyperparams/hits.yml``, their one source,
    without the rl-zoo keys. Read without importing ``sb3_hits`` (and torch); needs PyYAML.
    """
    try:
        import yaml
    except ImportError as error:
        raise ImportError(
            f"HITS_KWARGS are read from rl_zoo_hyperparams/hits.yml, which needs PyYAML ({error}): pip install pyyaml."
        ) from error
    package = importlib.util.find_spec("sb3_hits")
    folders = [] if package is None else list(package.submodule_search_locations or [])
    # Installed by a wheel inside the package; at the top of a source checkout.
    candidates = [pathlib.Path(folder) / "rl_zoo_hyperparams" / "hits.yml" for folder in folders] + [
        pathlib.Path(folder).parent / "rl_zoo_hyperparams" / "hits.yml" for folder in folders
    ]
    path = next((candidate for candidate in candidates if candidate.is_file()), None)
    if path is None:
        raise FileNotFoundError(f"HITS_KWARGS need sb3_hits's rl_zoo_hyperparams/hits.yml, not found in {folders}.")
    entry = yaml.safe_load(path.read_text())["MomentumGate-v1"]
    return {key: value for key, value in entry.items() if key not in _ZOO_KEYS}


def __getattr__(name: str) -> Any:
    if name == "HITS_KWARGS":
        return hits_kwargs()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
