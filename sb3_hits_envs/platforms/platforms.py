"""
Platforms: a ball has to time its moves on two moving platforms to reach a goal on an upper ledge.

A 2-D physics environment on pymunk (SPEC §3.1; the paper's original used Box2D). Units are metres and seconds,
y points up. The play area is x in [-1, 1]:

* ground: x in [-1, 0.5], top at y = -0.6; the ball starts on it at (-0.8, -0.55);
* trigger: a 0.1 x 0.1 box at (0, -0.55) on the ground, passed by the ball's centre when it rolls across;
* pit: x in [0.5, 1] above a catch floor (top at y = -1), with platform0, an elevator that always moves;
* platform1 at x in [0, 0.5]: at rest up (top at y = 0.4, level with the ledge) until the trigger fires,
  then one cosine cycle down and back up (lowest top at y = -0.1, the elevator's highest top);
* upper ledge: x in [-1, 0], top at y = 0.4; the goal lies on it.

The solution: roll right across the trigger, onto the elevator while it is down, ride it up, roll left onto
platform1 while both are at their turning points (tops at y = -0.1), ride platform1 up and roll left to the goal.
A ball that falls into the pit (below a raised elevator) cannot come back.

Timing: the elevator (period ≈ 125.7 steps) is lowest at steps ≈ 18.8 + 125.7k and highest at ≈ 81.7 + 125.7k;
platform1 is lowest ≈ 94 steps after the trigger fires. So the trigger must fire when the elevator is about
half-way down (phase 3t - 0.8π ≈ π), and the ball, rolling on at full speed (0.9 m/s), reaches the pit a few steps
after the elevator's lowest point; it climbs the remaining step of about 1 cm with momentum and force. The
scripted controller (``sb3_hits_envs.platforms.scripted``) solves the task with SPEC's exact numbers (no value had to
be changed) for launch phases within a window of about 1 rad (≈ 20 steps) per elevator cycle.

Choices SPEC leaves open: the walls are 4 m high (y in [-2, 2]); the trigger fires whenever it is inactive and
the ball's centre is inside it (so a ball resting in it re-fires it after a cycle); the platforms' observed
velocities are those of the coming physics step (finite differences of the exact positions).

Pymunk-specific choices (Box2D's defaults of the original, made explicit where pymunk differs):

* friction 0.2 and restitution 0.4 on ball contacts: pymunk multiplies the two shapes' coefficients (Box2D takes
  the geometric mean of frictions and the maximum of restitutions), so the ball carries (1.0, 0.4) and every
  other shape (0.2, 1.0);
* ``collision_slop`` = 0.005 (Box2D's linear slop) instead of pymunk's default 0.1, which is twice the ball's
  radius in these units;
* the kinematic platforms get, before each physics step, their exact position at the current step and the
  velocity that takes them exactly to their position at the next step, so contacts see the true platform
  velocity and the ball rides along;
* the space is built anew in ``reset`` (cheap), so no cached contact from an earlier episode changes a
  trajectory: the same seed gives the same episode.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pymunk
from gymnasium import Env, spaces

from sb3_hits_envs.core import SubgoalRenderMixin, SubgoalSpec

__all__ = ["PlatformsEnv", "PlatformsTimeEnv"]

DT = 1.0 / 60.0
GRAVITY = (0.0, -9.8)
EPISODE_LENGTH = 500  # T; used for the time entry of PlatformsTime (truncation comes from the TimeLimit)

# Static geometry as (centre, size) boxes.
STATIC_BOXES: tuple[tuple[tuple[float, float], tuple[float, float]], ...] = (
    ((0.0, -1.5), (2.0, 1.0)),  # catch floor below the pit
    ((-0.25, -0.95), (1.5, 0.7)),  # ground, x in [-1, 0.5], top at -0.6
    ((-1.5, 0.0), (1.0, 4.0)),  # left wall, inner face at x = -1
    ((1.5, 0.0), (1.0, 4.0)),  # right wall, inner face at x = 1
    ((-0.5, 0.35), (1.0, 0.1)),  # upper ledge, x in [-1, 0], top at 0.4
)
PLATFORM_SIZE = (0.5, 0.1)
PLATFORM0_X = 0.75
PLATFORM1_X = 0.25
PLATFORM1_REST_Y = 0.35  # centre of platform1 at rest: top level with the ledge
# Platform1 moves for one cosine period of 2·τ·dt, π / dt ≈ 188.5 steps; the trigger stays active as long.
TRIGGER_ACTIVE_STEPS = round(math.pi / DT)  # = 188
TRIGGER_CENTER = (0.0, -0.55)
TRIGGER_HALF_SIZE = 0.05

BALL_RADIUS = 0.05
BALL_DENSITY = 1.0
BALL_START = (-0.8, -0.55)
FORCE_SCALE = 0.1
MAX_BALL_VELOCITY = 0.9
MAX_BALL_ANGULAR_VELOCITY = 19.9
ANGULAR_VELOCITY_SCALE = 20.0

GOAL_Y = 0.45  # ball centre resting on the ledge
GOAL_X_CENTER = -0.5
GOAL_X_RANGE = 0.1
GOAL_TOLERANCE = 0.05

# pymunk combines contact coefficients by multiplication (see the module docstring).
BALL_FRICTION, WORLD_FRICTION = 1.0, 0.2
BALL_ELASTICITY, WORLD_ELASTICITY = 0.4, 1.0
COLLISION_SLOP = 0.005

# Subgoal space: ball position over the play area and velocity within its clipping range.
SUBGOAL_LOW = np.array([-1.0, -1.0, -MAX_BALL_VELOCITY, -MAX_BALL_VELOCITY], dtype=np.float32)
SUBGOAL_HIGH = np.array([1.0, 0.8, MAX_BALL_VELOCITY, MAX_BALL_VELOCITY], dtype=np.float32)


def platform0_y(step: int) -> float:
    """
    Centre height of platform0 (the elevator) after ``step`` env steps.

    :param step: env steps since the episode start
    :return: the y coordinate of the platform's centre
    """
    return -0.4 + 0.25 * math.sin(3.0 * step * DT - 0.8 * math.pi)


def platform1_y(steps_since_trigger: int | None) -> float:
    """
    Centre height of platform1.

    :param steps_since_trigger: env steps since the trigger fired, or ``None`` while the trigger is inactive
    :return: the y coordinate of the platform's centre
    """
    if steps_since_trigger is None or steps_since_trigger >= TRIGGER_ACTIVE_STEPS:
        return PLATFORM1_REST_Y
    return 0.1 + 0.25 * math.cos(2.0 * steps_since_trigger * DT)


class PlatformsEnv(SubgoalRenderMixin, Env):
    """
    Platforms-v1 (SPEC §3.1): a ball, two moving platforms and a trigger.

    Action: ``Box([-1], [1])``, a horizontal force ``0.1 · a`` at the ball's centre for one step of 1/60 s.
    After each physics step the ball's velocity components are clipped to ±0.9 and its angular velocity to ±19.9.

    ``observation["observation"]`` (13 entries):

    0-1. ball position (x, y)
    2-3. ball velocity (vx, vy)
    4. ball angular velocity / 20
    5-8. platform0 (elevator) centre x, y and velocity vx, vy
    9-12. platform1 centre x, y and velocity vx, vy

    Platform velocities are those of the coming physics step. ``achieved_goal`` is the ball position,
    ``desired_goal`` = ``(-0.5 + U(-0.1, 0.1), 0.45)`` drawn in ``reset`` from ``self.np_random``. Success
    (reward 0, terminated) when ``‖ball - goal‖ <= 0.05``, otherwise reward -1.

    Subgoal space: ball position in [-1, 1] x [-1, 0.8] (threshold 0.05) and velocity in [-0.9, 0.9]²
    (threshold 0.2); every level observes the full observation.

    :param render_mode: ``"human"``, ``"rgb_array"`` or ``None``
    :param original_platform1_velocity: give platform1, while it moves, the velocity the paper's original env
        gave it, ``-0.75 · sin(2τ·dt)``: the elevator's angular frequency 3 in place of platform1's 2, so its
        contacts and its observed velocity are 1.5 times its real speed (its positions stay exact). False (the
        default): the velocity that takes it to its next position.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 60}
    _OBS_DIM = 13

    def __init__(self, render_mode: str | None = None, original_platform1_velocity: bool = False) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}."
            )
        self.render_mode = render_mode
        self.original_platform1_velocity = original_platform1_velocity
        low, high = self._observation_bounds()
        goal_box = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(low, high, dtype=np.float32),
                "achieved_goal": goal_box,
                "desired_goal": goal_box,
            }
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.subgoal_spec = self._make_subgoal_spec()
        self._goal = np.array([GOAL_X_CENTER, GOAL_Y], dtype=np.float32)
        self._step_count = 0
        self._trigger_step: int | None = None  # env step at which the trigger fired, None while inactive
        self._human_window: Any = None
        self._build_space()

    # ------------------------------------------------------------------ construction
    def _observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        # Everything stays within [-1, 1]: the walls and floors bound the ball, velocities are clipped, and the
        # platforms move by at most 0.75 m/s.
        return -np.ones(self._OBS_DIM, dtype=np.float32), np.ones(self._OBS_DIM, dtype=np.float32)

    def _make_subgoal_spec(self) -> SubgoalSpec:
        return SubgoalSpec(
            space=spaces.Box(SUBGOAL_LOW, SUBGOAL_HIGH, dtype=np.float32),
            thresholds=[0.05, 0.2],
            groups=[[0, 1], [2, 3]],
            indices=[0, 1, 2, 3],
        )

    def _build_space(self) -> None:
        space = pymunk.Space()
        space.gravity = GRAVITY
        space.collision_slop = COLLISION_SLOP
        for center, size in STATIC_BOXES:
            shape = pymunk.Poly(space.static_body, _box_vertices(center, size))
            shape.friction, shape.elasticity = WORLD_FRICTION, WORLD_ELASTICITY
            space.add(shape)
        self._platforms = []
        for x in (PLATFORM0_X, PLATFORM1_X):
            body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            body.position = (x, 0.0)
            shape = pymunk.Poly.create_box(body, PLATFORM_SIZE)
            shape.friction, shape.elasticity = WORLD_FRICTION, WORLD_ELASTICITY
            space.add(body, shape)
            self._platforms.append(body)
        mass = BALL_DENSITY * math.pi * BALL_RADIUS**2
        ball = pymunk.Body(mass, pymunk.moment_for_circle(mass, 0.0, BALL_RADIUS))
        ball.position = BALL_START
        ball_shape = pymunk.Circle(ball, BALL_RADIUS)
        ball_shape.friction, ball_shape.elasticity = BALL_FRICTION, BALL_ELASTICITY
        space.add(ball, ball_shape)
        self._space = space
        self._ball = ball

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """
        Put the ball at rest at its start, the platforms at their step-0 positions, deactivate the trigger and
        draw a new goal on the ledge.

        :param seed: seed for ``self.np_random``
        :param options: unused
        :return: the first observation and an info dict with ``is_success``
        """
        super().reset(seed=seed)
        self._build_space()
        self._step_count = 0
        self._trigger_step = None
        self._goal = np.array(
            [GOAL_X_CENTER + self.np_random.uniform(-GOAL_X_RANGE, GOAL_X_RANGE), GOAL_Y], dtype=np.float32
        )
        self._clear_shown_subgoal()
        self._prepare_platforms()
        obs = self._get_obs()
        if self.render_mode == "human":
            self.render()
        return obs, {"is_success": False}

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """
        Push the ball with a horizontal force ``0.1 · action`` for one physics step of 1/60 s.

        :param action: array of shape (1,) in [-1, 1]
        :return: observation, reward (0 on success, else -1), terminated (on success), truncated (always False:
            the registered TimeLimit truncates), info with ``is_success``
        """
        self._advance(min(max(float(action[0]), -1.0), 1.0))
        self._tick_shown_subgoal()
        obs = self._get_obs()
        dx = float(obs["achieved_goal"][0]) - float(self._goal[0])
        dy = float(obs["achieved_goal"][1]) - float(self._goal[1])
        success = dx * dx + dy * dy <= GOAL_TOLERANCE * GOAL_TOLERANCE
        if self.render_mode == "human":
            self.render()
        return obs, 0.0 if success else -1.0, success, False, {"is_success": success}

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None
    ) -> np.ndarray | float:
        """
        Sparse goal reward, vectorised over leading batch dimensions.

        :param achieved_goal: ball positions, shape ``(2,)`` or ``(n, 2)``
        :param desired_goal: goals, same shape
        :param info: unused (HER passes the infos)
        :return: 0.0 where ``‖achieved - desired‖ <= 0.05``, else -1.0 (a float for a single goal)
        """
        # float64 arithmetic on the (float32) goals, exactly as in ``step``, so that both always agree.
        difference = np.asarray(achieved_goal, dtype=np.float64) - np.asarray(desired_goal, dtype=np.float64)
        squared_distance = np.sum(np.square(difference), axis=-1)
        reward = np.where(squared_distance <= GOAL_TOLERANCE * GOAL_TOLERANCE, 0.0, -1.0)
        return float(reward) if reward.ndim == 0 else reward

    # ------------------------------------------------------------------ internals
    def _advance(self, action: float) -> None:
        """One physics step with the horizontal force ``0.1 · action``, the velocity clips and the trigger."""
        ball = self._ball
        ball.force = (FORCE_SCALE * action, 0.0)
        self._space.step(DT)
        vx, vy = ball.velocity
        if abs(vx) > MAX_BALL_VELOCITY or abs(vy) > MAX_BALL_VELOCITY:
            ball.velocity = (
                min(max(vx, -MAX_BALL_VELOCITY), MAX_BALL_VELOCITY),
                min(max(vy, -MAX_BALL_VELOCITY), MAX_BALL_VELOCITY),
            )
        if abs(ball.angular_velocity) > MAX_BALL_ANGULAR_VELOCITY:
            ball.angular_velocity = math.copysign(MAX_BALL_ANGULAR_VELOCITY, ball.angular_velocity)
        self._step_count += 1
        self._update_trigger()
        self._prepare_platforms()

    def _update_trigger(self) -> None:
        if self._trigger_step is not None and self._step_count - self._trigger_step >= TRIGGER_ACTIVE_STEPS:
            self._trigger_step = None  # one platform1 cycle is over: the trigger can fire again
        if self._trigger_step is None:
            x, y = self._ball.position
            if abs(x - TRIGGER_CENTER[0]) <= TRIGGER_HALF_SIZE and abs(y - TRIGGER_CENTER[1]) <= TRIGGER_HALF_SIZE:
                self._trigger_step = self._step_count

    def _steps_since_trigger(self, step: int) -> int | None:
        return None if self._trigger_step is None else step - self._trigger_step

    def _prepare_platforms(self) -> None:
        """Place the platforms for the current step and give them the velocity that reaches the next one."""
        step = self._step_count
        platform0, platform1 = self._platforms
        y0, y0_next = platform0_y(step), platform0_y(step + 1)
        platform0.position = (PLATFORM0_X, y0)
        platform0.velocity = (0.0, (y0_next - y0) / DT)
        steps_since_trigger = self._steps_since_trigger(step)
        y1, y1_next = platform1_y(steps_since_trigger), platform1_y(self._steps_since_trigger(step + 1))
        platform1.position = (PLATFORM1_X, y1)
        if self.original_platform1_velocity and steps_since_trigger is not None:
            platform1.velocity = (0.0, -0.75 * math.sin(2.0 * steps_since_trigger * DT))
        else:
            platform1.velocity = (0.0, (y1_next - y1) / DT)

    def _flat_observation(self) -> list[float]:
        ball = self._ball
        (x, y), (vx, vy) = ball.position, ball.velocity
        platform0, platform1 = self._platforms
        return [
            x,
            y,
            vx,
            vy,
            ball.angular_velocity / ANGULAR_VELOCITY_SCALE,
            PLATFORM0_X,
            platform0.position.y,
            0.0,
            platform0.velocity.y,
            PLATFORM1_X,
            platform1.position.y,
            0.0,
            platform1.velocity.y,
        ]

    def _get_obs(self) -> dict[str, np.ndarray]:
        observation = np.array(self._flat_observation(), dtype=np.float32)
        return {
            "observation": observation,
            "achieved_goal": observation[:2].copy(),
            "desired_goal": self._goal.copy(),
        }

    @property
    def trigger_active(self) -> bool:
        """Whether the trigger has fired and platform1 is on its cycle."""
        return self._trigger_step is not None

    # ------------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        """
        Draw the scene: static geometry, platforms, trigger (green while active, red otherwise), ball, goal and the
        shown subgoal as a ghost ball with its velocity as an arrow (and the time left as a bar for timed
        subgoals, or the due step for PlatformsTime's time entry).

        :return: an ``(H, W, 3)`` uint8 frame for ``rgb_array``, else None
        """
        if self.render_mode is None:
            return None
        frame = self._draw_frame()
        if self.render_mode == "rgb_array":
            return frame
        from sb3_hits_envs.drawbridge.drawbridge import _show_frame

        self._human_window = _show_frame(frame, self._human_window, self.metadata["render_fps"])
        return None

    def _draw_frame(self) -> np.ndarray:
        from PIL import Image, ImageDraw

        scale = 220.0
        x_min, y_max = -1.1, 0.8
        width, height = round(2.2 * scale), round(1.9 * scale)

        def px(x: float, y: float) -> tuple[float, float]:
            return (x - x_min) * scale, (y_max - y) * scale

        def box(center: tuple[float, float], size: tuple[float, float], **kwargs: Any) -> None:
            (cx, cy), (w, h) = center, size
            x0, y0 = px(cx - w / 2, cy + h / 2)
            x1, y1 = px(cx + w / 2, cy - h / 2)
            draw.rectangle([x0, y0, x1, y1], **kwargs)

        def circle(center: tuple[float, float], radius: float, **kwargs: Any) -> None:
            cx, cy = px(*center)
            r = radius * scale
            draw.ellipse([cx - r, cy - r, cx + r, cy + r], **kwargs)

        image = Image.new("RGB", (width, height), (235, 240, 245))
        draw = ImageDraw.Draw(image)
        for center, size in STATIC_BOXES:
            box(center, size, fill=(110, 110, 120))
        for body in self._platforms:
            box(
                (float(body.position[0]), float(body.position[1])),
                PLATFORM_SIZE,
                fill=(150, 100, 50),
                outline=(90, 55, 20),
                width=2,
            )
        trigger_colour = (60, 190, 80) if self.trigger_active else (210, 60, 50)
        box(TRIGGER_CENTER, (2 * TRIGGER_HALF_SIZE, 2 * TRIGGER_HALF_SIZE), outline=trigger_colour, width=3)
        goal = (float(self._goal[0]), float(self._goal[1]))
        circle(goal, GOAL_TOLERANCE, outline=(40, 170, 60), width=3)

        subgoal = self._shown_subgoal
        if subgoal is not None:
            ghost = (255, 140, 0)
            position = (float(subgoal[0]), float(subgoal[1]))
            circle(position, BALL_RADIUS, outline=ghost, width=2)
            start = px(*position)
            end = px(position[0] + 0.3 * float(subgoal[2]), position[1] + 0.3 * float(subgoal[3]))
            draw.line([start, end], fill=ghost, width=2)
            label = None
            time_left = self._shown_subgoal_time_left
            if time_left is not None:
                # Bar shrinking with the time left; 50 steps (HiTS' Δt_max here) span the full bar.
                bar = (width - 20) * min(max(time_left, 0.0), 50.0) / 50.0
                draw.rectangle([10, 6, 10 + bar, 12], fill=ghost)
                label = f"subgoal due in {time_left:.0f} steps"
            elif subgoal.shape[0] > 4:  # PlatformsTime: the subgoal holds the desired (normalised) time
                due = (float(subgoal[4]) + 1.0) / 2.0 * EPISODE_LENGTH
                label = f"subgoal due at step {due:.0f}"
            if label is not None:
                draw.text((10, 16), label, fill=(0, 0, 0))
        ball = self._ball
        ball_x, ball_y, angle = float(ball.position[0]), float(ball.position[1]), float(ball.angle)
        circle((ball_x, ball_y), BALL_RADIUS, fill=(40, 90, 200))
        # A spoke shows the ball's rotation.
        spoke = (ball_x + BALL_RADIUS * math.cos(angle), ball_y + BALL_RADIUS * math.sin(angle))
        draw.line([px(ball_x, ball_y), px(*spoke)], fill=(255, 255, 255), width=2)
        draw.text((width - 80, 16), f"step {self._step_count}", fill=(0, 0, 0))
        return np.asarray(image, dtype=np.uint8)

    def close(self) -> None:
        """Close the human-mode window, if any."""
        if self._human_window is not None:
            from sb3_hits_envs.drawbridge.drawbridge import _close_window

            _close_window(self._human_window)
            self._human_window = None


class PlatformsTimeEnv(PlatformsEnv):
    """
    PlatformsTime-v1: Platforms with the episode time in the observation, for HAC+time (SPEC §2, §3.1).

    ``observation["observation"]`` has 14 entries: those of :class:`PlatformsEnv` followed by
    ``time = 2 · step / T - 1`` with T = 500. The subgoal adds the time as a third group (index 13, bounds
    [-1, 1]) with threshold ``1.5 · 2 / T``: a subgoal is achieved only within one step of its desired time.

    :param render_mode: ``"human"``, ``"rgb_array"`` or ``None``
    :param original_platform1_velocity: as for :class:`PlatformsEnv`
    """

    _OBS_DIM = 14

    def _make_subgoal_spec(self) -> SubgoalSpec:
        return SubgoalSpec(
            space=spaces.Box(
                np.append(SUBGOAL_LOW, np.float32(-1.0)), np.append(SUBGOAL_HIGH, np.float32(1.0)), dtype=np.float32
            ),
            thresholds=[0.05, 0.2, 1.5 * 2.0 / EPISODE_LENGTH],
            groups=[[0, 1], [2, 3], [4]],
            indices=[0, 1, 2, 3, 13],
        )

    def _flat_observation(self) -> list[float]:
        values = super()._flat_observation()
        # Beyond T (only without the registered TimeLimit) the time is held at 1 to stay in the observation space.
        values.append(min(2.0 * self._step_count / EPISODE_LENGTH - 1.0, 1.0))
        return values


def _box_vertices(center: tuple[float, float], size: tuple[float, float]) -> list[tuple[float, float]]:
    """Corners of an axis-aligned box, counter-clockwise."""
    (cx, cy), (w, h) = center, size
    return [(cx - w / 2, cy - h / 2), (cx + w / 2, cy - h / 2), (cx + w / 2, cy + h / 2), (cx - w / 2, cy + h / 2)]
