"""
PlatformsBox2D: Platforms-v1 on Box2D, stepped the way the paper's original environment stepped it.

``Platforms-v1`` runs on pymunk. This twin has the same spaces, goal, subgoal spec, reward and rendering, but its
physics follows the original's Box2D loop step for step, so that a difference in learning between the two can be
put down to the physics engine (or not):

1. the force ``0.1 · a`` is applied at the ball's centre;
2. the platforms are placed at their positions for ``t = step · dt`` and given their analytic velocities
   (the elevator's derivative ``0.75 · cos(3t - 0.8π)``; platform1's ``-0.75 · sin(2τ·dt)`` while the trigger is
   active: the original scaled it with the elevator's angular frequency 3 instead of platform1's 2, so the
   contacts feel 1.5 times platform1's real speed; ``original_platform1_velocity=False`` uses the true
   derivative ``-0.5 · sin(2τ·dt)``);
3. one Box2D step of 1/60 s with 10 velocity and 8 position iterations, then the forces are cleared;
4. the ball's velocity components are clipped to ±0.9 and its angular velocity to ±19.9;
5. the trigger counts its active steps (τ) and goes inactive once τ reaches one platform1 cycle
   (2π / (2·dt) ≈ 188.5 steps); an inactive trigger fires when the ball's centre is strictly inside it;
6. the observation reads the bodies after the step: the platforms' positions where Box2D moved them
   (``position + velocity · dt``) and the velocities they were given.

Box2D's defaults are the original's: friction 0.2 on every fixture (geometric mean 0.2), the ball's restitution
0.4 (Box2D takes the maximum), polygon skin 0.01 and linear slop 0.005. Unlike the original, the world is built
anew in ``reset`` (so the same seed gives the same episode) and the first observation shows the platforms at
their step-0 positions rather than where the previous episode left them.

Stepped beside the original env (dyn_rl_benchmarks 1.0.3) with the same actions, a new one per episode, it gives
the same observations to float32 rounding (``benchmarks/investigations/platforms_engines.py --original``).

Needs the ``box2d`` package (``pip install box2d``; part of the ``envs`` extra).
"""

from __future__ import annotations

import math

from sb3_hits_envs._box2d import import_box2d
from sb3_hits_envs.platforms.platforms import (
    ANGULAR_VELOCITY_SCALE,
    BALL_DENSITY,
    BALL_ELASTICITY,
    BALL_RADIUS,
    BALL_START,
    DT,
    FORCE_SCALE,
    GRAVITY,
    MAX_BALL_ANGULAR_VELOCITY,
    MAX_BALL_VELOCITY,
    PLATFORM0_X,
    PLATFORM1_X,
    PLATFORM_SIZE,
    STATIC_BOXES,
    TRIGGER_CENTER,
    TRIGGER_HALF_SIZE,
    PlatformsEnv,
    platform0_y,
)

__all__ = ["PlatformsBox2DEnv"]

VELOCITY_ITERATIONS = 10
POSITION_ITERATIONS = 8
BOX2D_FRICTION = 0.2  # Box2D's default on every fixture, as in the original
# The trigger stays active for one platform1 cycle, counted in steps as the original did (not rounded).
TRIGGER_ACTIVE_TIME = 2.0 * math.pi / DT / 2.0


def elevator_velocity(time: float) -> float:
    """Vertical velocity of the elevator at ``time`` seconds (the analytic derivative)."""
    return 0.75 * math.cos(3.0 * time - 0.8 * math.pi)


class PlatformsBox2DEnv(PlatformsEnv):
    """
    PlatformsBox2D-v1: :class:`~sb3_hits_envs.platforms.PlatformsEnv` with the original's Box2D physics.

    Spaces, goal, reward, subgoal spec and rendering are those of Platforms-v1; the module docstring lists how a
    step runs.

    :param render_mode: ``"human"``, ``"rgb_array"`` or ``None``
    :param original_platform1_velocity: give platform1 the original's velocity, 1.5 times its true speed (True),
        or the true derivative of its motion (False)
    """

    def __init__(self, render_mode: str | None = None, original_platform1_velocity: bool = True) -> None:
        self._box2d = import_box2d("PlatformsBox2D-v1")
        self._trigger_elapsed = 0  # τ: steps counted since the trigger last fired; kept after it goes inactive
        super().__init__(render_mode=render_mode, original_platform1_velocity=original_platform1_velocity)

    def _build_space(self) -> None:
        box2d = self._box2d
        world = box2d.b2World(gravity=GRAVITY)
        for (cx, cy), (width, height) in STATIC_BOXES:
            world.CreateStaticBody(
                position=(cx, cy),
                fixtures=box2d.b2FixtureDef(
                    shape=box2d.b2PolygonShape(box=(width / 2, height / 2)), friction=BOX2D_FRICTION
                ),
            )
        self._platforms = []
        for x in (PLATFORM0_X, PLATFORM1_X):
            body = world.CreateKinematicBody(
                position=(x, 0.0),
                fixtures=box2d.b2FixtureDef(
                    shape=box2d.b2PolygonShape(box=(PLATFORM_SIZE[0] / 2, PLATFORM_SIZE[1] / 2)),
                    friction=BOX2D_FRICTION,
                ),
            )
            self._platforms.append(body)
        self._ball = world.CreateDynamicBody(
            position=BALL_START,
            fixtures=box2d.b2FixtureDef(
                shape=box2d.b2CircleShape(radius=BALL_RADIUS),
                density=BALL_DENSITY,
                friction=BOX2D_FRICTION,
                restitution=BALL_ELASTICITY,
            ),
        )
        self._world = world
        self._trigger_elapsed = 0

    def _platform1_state(self) -> tuple[float, float]:
        """Centre height and velocity of platform1 for the coming step."""
        phase = 2.0 * self._trigger_elapsed * DT
        y = 0.1 + 0.25 * math.cos(phase)
        if self._trigger_step is None:
            return y, 0.0
        speed_scale = 0.75 if self.original_platform1_velocity else 0.5
        return y, -speed_scale * math.sin(phase)

    def _prepare_platforms(self) -> None:
        """Place the platforms for the current step and give them their velocities (step 2 of the docstring)."""
        time = self._step_count * DT
        platform0, platform1 = self._platforms
        platform0.position = (PLATFORM0_X, platform0_y(self._step_count))
        platform0.linearVelocity = (0.0, elevator_velocity(time))
        y1, vy1 = self._platform1_state()
        platform1.position = (PLATFORM1_X, y1)
        platform1.linearVelocity = (0.0, vy1)

    def _advance(self, action: float) -> None:
        ball = self._ball
        ball.ApplyForce((FORCE_SCALE * action, 0.0), ball.worldCenter, True)
        self._prepare_platforms()
        self._world.Step(DT, VELOCITY_ITERATIONS, POSITION_ITERATIONS)
        self._world.ClearForces()
        vx, vy = ball.linearVelocity
        ball.linearVelocity = (
            min(max(vx, -MAX_BALL_VELOCITY), MAX_BALL_VELOCITY),
            min(max(vy, -MAX_BALL_VELOCITY), MAX_BALL_VELOCITY),
        )
        ball.angularVelocity = min(max(ball.angularVelocity, -MAX_BALL_ANGULAR_VELOCITY), MAX_BALL_ANGULAR_VELOCITY)
        self._update_trigger()
        self._step_count += 1

    def _update_trigger(self) -> None:
        if self._trigger_step is not None:
            self._trigger_elapsed += 1
            if self._trigger_elapsed >= TRIGGER_ACTIVE_TIME:
                self._trigger_step = None
        if self._trigger_step is None:
            x, y = self._ball.position
            if abs(x - TRIGGER_CENTER[0]) < TRIGGER_HALF_SIZE and abs(y - TRIGGER_CENTER[1]) < TRIGGER_HALF_SIZE:
                self._trigger_step = self._step_count
                self._trigger_elapsed = 0

    def _flat_observation(self) -> list[float]:
        ball = self._ball
        (x, y), (vx, vy) = ball.position, ball.linearVelocity
        platform0, platform1 = self._platforms
        return [
            x,
            y,
            vx,
            vy,
            ball.angularVelocity / ANGULAR_VELOCITY_SCALE,
            *platform0.position,
            *platform0.linearVelocity,
            *platform1.position,
            *platform1.linearVelocity,
        ]
