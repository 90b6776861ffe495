"""A scripted solution of Platforms, for tests and diagnostics: a reference trajectory, not a learner."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["ScriptedController"]


class ScriptedController:
    """
    A state machine on the observation that solves Platforms: trigger → elevator → platform1 → ledge → goal.

    It reads the elevator's phase φ = 3t - 0.8π from the elevator's height and velocity (sin φ and cos φ), waits
    left of the trigger and launches at full force when φ passes ``launch_phase``: then the trigger fires just
    early enough that platform1 is at its lowest when the elevator is at its highest, and the ball reaches the
    pit as the elevator is at its lowest. On the elevator it waits near the left edge, rolls left onto platform1
    shortly before the elevator's highest point, rides platform1 up and rolls to the goal. ``state`` names the
    current stage (``approach``, ``launch``, ``elevator``, ``transfer``, ``platform1``, ``ledge``).

    A reference for tests and diagnostics (e.g. timed subgoals read off its trajectory), not a learner.

    :param launch_phase: elevator phase (rad) at which to launch from the waiting point
    :param x_wait: where to wait for the launch
    """

    def __init__(self, launch_phase: float = 2.0, x_wait: float = -0.3) -> None:
        self.launch_phase = launch_phase
        self.x_wait = x_wait
        self.state = "approach"
        self._previous_phase: float | None = None

    @staticmethod
    def _hold(x: float, vx: float, target: float) -> float:
        return float(np.clip(20.0 * (target - x) - 3.0 * vx, -1.0, 1.0))

    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        o = obs["observation"]
        x, y, vx = float(o[0]), float(o[1]), float(o[2])
        elevator_y, elevator_vy, platform1_center_y, platform1_vy = (float(v) for v in o[[6, 8, 10, 12]])
        phase = math.atan2((elevator_y + 0.4) / 0.25, elevator_vy / 0.75)
        crossed = (
            self._previous_phase is not None
            and self._previous_phase < self.launch_phase <= phase
            and phase - self._previous_phase < 1.0  # not the wrap-around from π to -π
        )
        self._previous_phase = phase
        action = None
        if self.state == "approach":
            if abs(x - self.x_wait) < 0.01 and abs(vx) < 0.05 and crossed:
                self.state = "launch"
            else:
                action = self._hold(x, vx, self.x_wait)
        if action is None and self.state == "launch":
            if x > 0.58 and y > -0.56:
                self.state = "elevator"
            else:
                action = 1.0
        if action is None and self.state == "elevator":
            # The elevator is highest at φ = π/2; start rolling left a little before, once platform1 is low.
            if elevator_vy > 0.0 and phase > math.pi / 2 - 0.35 and platform1_center_y < 0.0:
                self.state = "transfer"
            else:
                action = self._hold(x, vx, 0.62)
        if action is None and self.state == "transfer":
            if x < 0.42:
                self.state = "platform1"
            else:
                action = -1.0
        if action is None and self.state == "platform1":
            if platform1_center_y > 0.345 and abs(platform1_vy) < 0.02:
                self.state = "ledge"
            else:
                action = self._hold(x, vx, 0.25)
        if action is None:
            action = self._hold(x, vx, float(obs["desired_goal"][0]))
        return np.array([action], dtype=np.float32)
