"""
Drawbridge: a ship on a river has to pass a drawbridge that only opens late in the episode.

A pure-NumPy / pure-Python environment (SPEC §3.2). The ship can only speed up (unfurled sails push it, there is
no brake) and bounces back off the closed bridge, so the fastest solution waits with furled sails and times the
acceleration such that the ship reaches the bridge just as it becomes passable. This needs the timing
information that timed subgoals (HiTS) give the lower level.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import Env, spaces

from sb3_hits_envs.core import SubgoalRenderMixin, SubgoalSpec

__all__ = ["DrawbridgeEnv"]

# Dynamics constants (SPEC §3.2). Positions in river units (0 .. RIVER_LENGTH), velocities per env step.
RIVER_LENGTH = 10.0
SAIL_RATE = 0.03  # change of the sails per step at |action| = 1
SAIL_ACCELERATION = 1e-4  # velocity gained per step with fully unfurled sails
MAX_VELOCITY = 0.03
BRIDGE_POSITION = 4.3  # the ship collides when past this point while the bridge is closed
BRIDGE_OPENS_AT = 500  # step at which the bridge starts to open
BRIDGE_DEGREES_PER_STEP = 0.4
BRIDGE_PASSABLE_ANGLE = -25.0  # degrees; the bridge blocks the ship while its angle is above this
COLLISION_RESTITUTION = 0.1
EPISODE_LENGTH = 1000  # T; used to normalise the bridge phase (truncation itself comes from the TimeLimit)

GOAL = 0.8  # desired normalised ship position (ship_pos = 2 · pos / RIVER_LENGTH - 1, i.e. pos = 9)
GOAL_TOLERANCE = 0.1  # success when |ship_pos - GOAL| <= tolerance, i.e. pos in [8.5, 9.5]


class DrawbridgeEnv(SubgoalRenderMixin, Env):
    """
    Drawbridge-v1 (SPEC §3.2).

    Each step: ``sails += 0.03 · a`` (clipped to [0, 1]), ``pos += vel`` (clipped to [0, 10]),
    ``vel += 1e-4 · sails`` (clipped to ±0.03); while the bridge angle is above -25° a ship past 4.3 that moves
    forward bounces back with ``vel = -0.1 · vel``. The bridge angle is ``-min(max(step - 500, 0) · 0.4, 90)``
    degrees, evaluated with the number of steps taken before the current one, so the bridge is passable from
    step 563 on and fully open at step 725.

    ``observation["observation"]`` (4 entries, all in [-1, 1]):

    0. ``ship_pos = 2 · pos / 10 - 1``
    1. ``ship_vel = vel / 0.03``
    2. ``sails_unfurled = 2 · sails - 1``
    3. ``bridge_phase = 2 · step / T - 1`` with T = 1000 (clipped to 1 if the env runs longer than T)

    ``achieved_goal = [ship_pos]``, ``desired_goal = [0.8]``; success (reward 0, terminated) when
    ``|achieved_goal - desired_goal| <= 0.1``, otherwise reward -1.

    Subgoal space: ``(ship_pos, ship_vel, sails_unfurled)`` in [-1, 1]³, one group per dimension with thresholds
    (0.05, 0.2, 0.1); the lower level observes all four entries (it needs the bridge phase).

    :param render_mode: ``"human"``, ``"rgb_array"`` or ``None``
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 50}
    # The paper reports the return here (the steps to the goal), and an evaluation episode that fails counts −1 per
    # step of the time limit (one that a hierarchy's subgoal budget cut short would otherwise look better).
    objective = "return"
    failure_return_per_step = -1.0

    def __init__(self, render_mode: str | None = None) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}."
            )
        self.render_mode = render_mode
        unit_box = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32),
                "achieved_goal": unit_box,
                "desired_goal": unit_box,
            }
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.subgoal_spec = SubgoalSpec(
            space=spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32),
            thresholds=[0.05, 0.2, 0.1],
            indices=[0, 1, 2],
            low_observation_indices=[0, 1, 2, 3],
        )
        self._desired_goal = np.array([GOAL], dtype=np.float32)
        # Plain Python floats: much cheaper than NumPy scalars for this tiny per-step arithmetic.
        self._pos = 0.0
        self._vel = 0.0
        self._sails = 0.0
        self._step_count = 0
        self._human_window: Any = None

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """
        Put the ship at the start of the river, at rest with furled sails; the bridge is closed.

        :param seed: seed for ``self.np_random`` (the env itself is deterministic)
        :param options: unused
        :return: the first observation and an info dict with ``is_success``
        """
        super().reset(seed=seed)
        self._pos = 0.0
        self._vel = 0.0
        self._sails = 0.0
        self._step_count = 0
        self._clear_shown_subgoal()
        obs = self._get_obs()
        if self.render_mode == "human":
            self.render()
        return obs, {"is_success": False}

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """
        Change the sails by ``0.03 · action`` and move the ship one step.

        :param action: array of shape (1,) in [-1, 1]
        :return: observation, reward (0 on success, else -1), terminated (on success), truncated (always False:
            the registered TimeLimit truncates), info with ``is_success``
        """
        a = min(max(float(action[0]), -1.0), 1.0)
        self._sails = min(max(self._sails + SAIL_RATE * a, 0.0), 1.0)
        self._pos = min(max(self._pos + self._vel, 0.0), RIVER_LENGTH)
        self._vel = min(max(self._vel + SAIL_ACCELERATION * self._sails, -MAX_VELOCITY), MAX_VELOCITY)
        if bridge_angle(self._step_count) > BRIDGE_PASSABLE_ANGLE and self._pos > BRIDGE_POSITION and self._vel > 0.0:
            self._vel = -COLLISION_RESTITUTION * self._vel
        self._step_count += 1
        self._tick_shown_subgoal()
        obs = self._get_obs()
        # Same float64 arithmetic on the float32 goals as compute_reward, so both always agree.
        success = abs(float(obs["achieved_goal"][0]) - float(self._desired_goal[0])) <= GOAL_TOLERANCE
        if self.render_mode == "human":
            self.render()
        return obs, 0.0 if success else -1.0, success, False, {"is_success": success}

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None
    ) -> np.ndarray | float:
        """
        Sparse goal reward, vectorised over leading batch dimensions.

        :param achieved_goal: shape ``(1,)`` or ``(n, 1)``
        :param desired_goal: same shape as ``achieved_goal``
        :param info: unused (HER passes the infos)
        :return: 0.0 where ``|achieved - desired| <= 0.1``, else -1.0 (a float for a single goal)
        """
        distance = np.abs(np.asarray(achieved_goal, dtype=np.float64) - np.asarray(desired_goal, dtype=np.float64))
        reward = np.where(distance[..., 0] <= GOAL_TOLERANCE, 0.0, -1.0)
        return float(reward) if reward.ndim == 0 else reward

    def _get_obs(self) -> dict[str, np.ndarray]:
        ship_pos = 2.0 * self._pos / RIVER_LENGTH - 1.0
        phase = min(2.0 * self._step_count / EPISODE_LENGTH - 1.0, 1.0)
        return {
            "observation": np.array(
                [ship_pos, self._vel / MAX_VELOCITY, 2.0 * self._sails - 1.0, phase], dtype=np.float32
            ),
            "achieved_goal": np.array([ship_pos], dtype=np.float32),
            "desired_goal": self._desired_goal.copy(),
        }

    # ------------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        """
        Draw the river, the bridge, the goal zone, the ship (sail height = unfurled fraction, arrow = velocity) and
        the shown subgoal as a ghost ship with the time left as a bar.

        :return: an ``(H, W, 3)`` uint8 frame for ``rgb_array``, else None
        """
        if self.render_mode is None:
            return None
        frame = self._draw_frame()
        if self.render_mode == "rgb_array":
            return frame
        self._human_window = _show_frame(frame, self._human_window, self.metadata["render_fps"])
        return None

    def _draw_frame(self) -> np.ndarray:
        from PIL import Image, ImageDraw

        width, height = 600, 200
        margin = 20
        scale = (width - 2 * margin) / RIVER_LENGTH
        water_y = 130

        def px(pos: float) -> float:
            return margin + pos * scale

        image = Image.new("RGB", (width, height), (225, 238, 250))
        draw = ImageDraw.Draw(image)
        draw.rectangle([0, water_y, width, height], fill=(70, 130, 200))
        # Goal zone: pos in [8.5, 9.5].
        low = (GOAL - GOAL_TOLERANCE + 1.0) / 2.0 * RIVER_LENGTH
        high = (GOAL + GOAL_TOLERANCE + 1.0) / 2.0 * RIVER_LENGTH
        draw.rectangle([px(low), water_y - 4, px(high), water_y + 4], fill=(60, 190, 80))
        # Bridge: a leaf across the ship's path at mast height (a closed leaf meets the bow of a ship at
        # pos 4.3), hinged on its left end and raised by the bridge angle; red while it blocks the ship.
        hinge_x, hinge_y = px(BRIDGE_POSITION) + 22, water_y - 40
        draw.ellipse([hinge_x - 5, hinge_y - 5, hinge_x + 5, hinge_y + 5], fill=(90, 90, 90))
        angle = np.deg2rad(bridge_angle(self._step_count))
        leaf = 60
        end = (hinge_x + leaf * np.cos(angle), hinge_y + leaf * np.sin(angle))
        passable = bridge_angle(self._step_count) <= BRIDGE_PASSABLE_ANGLE
        draw.line([(hinge_x, hinge_y), end], fill=(60, 160, 60) if passable else (200, 60, 50), width=6)

        def ship(pos: float, sails: float, vel: float, colour: tuple[int, ...], outline_only: bool) -> None:
            x = px(pos)
            hull = [(x - 22, water_y - 12), (x + 22, water_y - 12), (x + 14, water_y + 2), (x - 14, water_y + 2)]
            mast_top = water_y - 55
            sail_height = 38 * min(max(sails, 0.0), 1.0)
            if outline_only:
                draw.polygon(hull, outline=colour, width=2)
                if sail_height > 0:
                    draw.rectangle([x - 14, mast_top, x + 10, mast_top + sail_height], outline=colour, width=2)
            else:
                draw.polygon(hull, fill=colour)
                draw.line([(x, water_y - 12), (x, mast_top)], fill=(60, 40, 20), width=2)
                if sail_height > 0:
                    draw.rectangle([x - 14, mast_top, x + 10, mast_top + sail_height], fill=(250, 250, 245))
            arrow = 60 * vel / MAX_VELOCITY
            if abs(arrow) > 1:
                draw.line([(x, water_y + 12), (x + arrow, water_y + 12)], fill=colour, width=3)

        subgoal = self._shown_subgoal
        if subgoal is not None:
            ship_pos, ship_vel, sails = (float(v) for v in subgoal[:3])
            ghost = (255, 140, 0)
            ship((ship_pos + 1.0) / 2.0 * RIVER_LENGTH, (sails + 1.0) / 2.0, ship_vel * MAX_VELOCITY, ghost, True)
            time_left = self._shown_subgoal_time_left
            if time_left is not None:
                # Bar shrinking with the time left; 200 steps (HiTS' Δt_max for this env) span the full bar.
                bar = (width - 2 * margin) * min(max(time_left, 0.0), 200.0) / 200.0
                draw.rectangle([margin, 8, margin + bar, 16], fill=ghost)
                draw.text((margin, 20), f"subgoal due in {time_left:.0f} steps", fill=(0, 0, 0))
        ship(self._pos, self._sails, self._vel, (150, 90, 40), False)
        draw.text((width - 120, 20), f"step {self._step_count}", fill=(0, 0, 0))
        return np.asarray(image, dtype=np.uint8)

    def close(self) -> None:
        """Close the human-mode window, if any."""
        if self._human_window is not None:
            _close_window(self._human_window)
            self._human_window = None


def bridge_angle(step: int) -> float:
    """
    The bridge's angle in degrees (0 = closed, -90 = fully open) after ``step`` env steps.

    :param step: number of steps taken so far in the episode
    :return: the angle in degrees
    """
    return -min(max(step - BRIDGE_OPENS_AT, 0) * BRIDGE_DEGREES_PER_STEP, 90.0)


def _show_frame(frame: np.ndarray, window: Any, fps: int) -> Any:
    """Show a frame in a window (pygame if installed, else matplotlib) and return the window handle."""
    try:
        import pygame
    except ImportError:
        import matplotlib.pyplot as plt

        if window is None:
            window = plt.imshow(frame)
            plt.axis("off")
        else:
            window.set_data(frame)
        plt.pause(1.0 / fps)
        return window
    if window is None:
        pygame.init()
        window = pygame.display.set_mode((frame.shape[1], frame.shape[0]))
    pygame.event.pump()
    window.blit(pygame.surfarray.make_surface(frame.swapaxes(0, 1)), (0, 0))
    pygame.display.flip()
    return window


def _close_window(window: Any) -> None:
    """Close a window made by :func:`_show_frame`."""
    if hasattr(window, "blit"):
        import pygame

        pygame.display.quit()
    else:
        import matplotlib.pyplot as plt

        plt.close(window.figure)
