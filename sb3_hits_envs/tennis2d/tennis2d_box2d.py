"""
Tennis2DBox2D: Tennis2D-v1 on Box2D, stepped the way the paper's original environment stepped it.

``Tennis2D-v1`` runs on pymunk with substeps. This twin has the same spaces, goal, reward, subgoal spec, hindsight
filter and rendering, but its physics follows the original's Box2D world, so that a difference in learning between
the two can be put down to the physics engine (or not). One 10 ms step:

1. each joint motor is set to a speed of ±200 rad/s (the action's sign) with its maximum torque capped at
   ``|a| · max_torque``: torque control, as in the original;
2. the ball's air drag ``-5e-7 · |v| · v`` is applied as a force at its centre;
3. one Box2D step of 10 ms with 10 velocity and 8 position iterations (Box2D applies the links' linear damping 0.1
   and angular damping 4.4 itself, before its constraint solve), then the forces are cleared;
4. a ball-ground contact that began during the step counts one bounce (at most one per step);
5. the observation reads the joints (angle and speed of each revolute joint) and the ball after the step.

World (the original's): ground box over x ∈ [-9, 15] with its top at y = 0; rods (0.05 × 0.5 m, density 0.1) and
racket (0.5 × 0.03 m, density 0.1, restitution 0.75) built upright at x = 1 and joined by revolute joints with
limits ±0.7π, ±0.7π, ±0.3π; the ball (radius 0.05, density 0.01, restitution 0.9) is a bullet (continuous
collision detection). Rods and ball share a negative collision group (they never touch each other), so the ball
meets the racket and the ground only. Box2D's defaults everywhere else: friction 0.2 on every fixture,
restitution mixed by maximum, polygon skin 0.01, no restitution below 1 m/s.

The original's ball gun never set the ball's spin (a misspelt attribute in its physics library), so each ball
kept the spin it had at the end of the previous episode: about +100 rad/s after a ball that rolled away behind
the robot, which makes the next ball skid less at its first bounce and arrive about 15 steps earlier and faster.
``original_ball_spin=True`` (the default) keeps that behaviour: the gun's spin is drawn (the random stream is
unchanged) but the ball starts with the previous episode's last spin (0 in a new env's first episode).
``False`` gives the ball the drawn spin N(0, 5) as the spec describes.

As in the original, the world is kept between episodes: ``reset()`` moves the robot back to its initial pose at
rest with the motors off and shoots the ball, while the joints keep their solver state (warm-start impulses), so
an episode depends slightly on the ones before it (and, with the original's spin, its ball does too). This is
how training runs (its resets take no seed). ``reset(seed=s)`` builds a new world instead, so that the same seed
gives the same episode on any instance, as on a new env (whose first ball has no spin).

Unlike ``Tennis2D-v1``, a ball leaving the field stays in the simulation (as in the original: it rolls on or falls
off the ground's end) and its bounces are still counted; ``info["ball_out"]`` reports that its centre has left
x ∈ [-1, 8] during the episode.

Needs the ``box2d`` package (``pip install box2d``; part of the ``envs`` extra).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sb3_hits_envs._box2d import import_box2d
from sb3_hits_envs.tennis2d.tennis2d import Tennis2DEnv

__all__ = ["Tennis2DBox2DEnv"]

VELOCITY_ITERATIONS = 10
POSITION_ITERATIONS = 8
# The ground box of the original: centre (3, -10), half-extents (12, 10).
GROUND_CENTER = (3.0, -10.0)
GROUND_HALF_EXTENTS = (12.0, 10.0)
_NO_CONTACT_GROUP = -1  # rods and ball: a negative group never collides with itself


class Tennis2DBox2DEnv(Tennis2DEnv):
    """
    Tennis2DBox2D-v1: :class:`~sb3_hits_envs.tennis2d.Tennis2DEnv` with the original's Box2D physics.

    Spaces, goal, reward, subgoal spec and rendering are those of Tennis2D-v1; the module docstring lists how a
    step runs and how the ball's spin carries over.

    :param render_mode: ``"human"``, ``"rgb_array"`` or ``None``
    :param original_ball_spin: start each ball with the previous episode's last spin, as the original did
        (True), or with the gun's drawn spin (False)
    """

    def __init__(self, render_mode: str | None = None, original_ball_spin: bool = True) -> None:
        self._box2d = import_box2d("Tennis2DBox2D-v1")
        self.original_ball_spin = bool(original_ball_spin)
        self._ball_left_field = False
        super().__init__(render_mode=render_mode, n_substeps=1)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """
        Start an episode: in the world of the episodes before (as the original did), or, given a seed, in a new one.

        :param seed: seed of ``self.np_random``; also builds a new world, so that the episode is reproducible
        :param options: unused
        :return: observation dict and info
        """
        if seed is not None:
            # Box2D's warm-start impulses and the ball's spin would carry over from the episodes before.
            self._world = None
        return super().reset(seed=seed, options=options)

    # ------------------------------------------------------------------ world
    def _build_space(self) -> None:
        self._ball_left_field = False
        if getattr(self, "_world", None) is not None:
            # The original kept its world: bodies are moved back, the joints keep their solver state.
            self._place_robot_box2d()
            return
        self._build_world()

    def _build_world(self) -> None:
        """Create the Box2D world, the robot built upright and the ball (once, in ``__init__``)."""
        box2d = self._box2d
        world = box2d.b2World(gravity=(0.0, self.gravity), contactListener=_bounce_listener(self))
        self._ground = world.CreateStaticBody(
            position=GROUND_CENTER, shapes=box2d.b2PolygonShape(box=GROUND_HALF_EXTENTS)
        )
        no_contact = box2d.b2Filter(groupIndex=_NO_CONTACT_GROUP)
        rod_fixture = box2d.b2FixtureDef(
            shape=box2d.b2PolygonShape(box=(0.5 * self.rod_width, 0.5 * self.rod_length)),
            density=self.rod_density,
            filter=no_contact,
        )
        # Built upright (every joint at angle 0), then placed at the initial pose.
        rods = [
            world.CreateDynamicBody(position=(self.base_x, (index + 0.5) * self.rod_length), fixtures=rod_fixture)
            for index in range(2)
        ]
        racket = world.CreateDynamicBody(
            position=(self.base_x, 2.0 * self.rod_length + 0.5 * self.racket_thickness),
            fixtures=box2d.b2FixtureDef(
                shape=box2d.b2PolygonShape(box=(0.5 * self.racket_width, 0.5 * self.racket_thickness)),
                density=self.racket_density,
                restitution=self.racket_restitution,
            ),
        )
        self._links = (rods[0], rods[1], racket)
        for body in self._links:
            body.linearDamping = self.linear_damping
            body.angularDamping = self.angular_damping
        parents = (self._ground, rods[0], rods[1])
        self._joints = [
            world.CreateRevoluteJoint(
                bodyA=parent,
                bodyB=child,
                anchor=(self.base_x, index * self.rod_length),
                lowerAngle=-float(limit),
                upperAngle=float(limit),
                enableLimit=True,
                enableMotor=True,
                maxMotorTorque=0.0,
            )
            for index, (parent, child, limit) in enumerate(zip(parents, self._links, self._limits))
        ]
        self._ball = world.CreateDynamicBody(
            position=(self.gun_x, 4.0),
            fixtures=box2d.b2FixtureDef(
                shape=box2d.b2CircleShape(radius=self.ball_radius),
                density=self.ball_density,
                restitution=self.ball_restitution,
                filter=no_contact,
            ),
            bullet=True,
        )
        self._world = world
        self._place_robot_box2d()

    def _place_robot_box2d(self) -> None:
        """Move the links to the initial joint angles, at rest, with the motors off (what the original's reset did)."""
        for body, (position, angle) in zip(self._links, self._link_poses(np.asarray(self.initial_joint_angles))):
            body.position = position
            body.angle = angle
            body.linearVelocity = (0.0, 0.0)
            body.angularVelocity = 0.0
        for joint in self._joints:
            joint.maxMotorTorque = 0.0
            joint.motorSpeed = 0.0

    # ------------------------------------------------------------------ engine hooks
    def _shoot_ball(self, position: tuple[float, float], velocity: tuple[float, float], spin: float) -> None:
        ball = self._ball
        ball.position = position
        ball.angle = 0.0
        ball.linearVelocity = velocity
        if not self.original_ball_spin:
            ball.angularVelocity = spin  # else it keeps its spin, as the original's gun left it

    def _advance(self, relative_torques: list[float]) -> None:
        for joint, relative, max_torque in zip(self._joints, relative_torques, self.max_torques):
            joint.motorSpeed = math.copysign(self._MOTOR_SPEED, relative) if relative != 0.0 else 0.0
            joint.maxMotorTorque = abs(relative) * max_torque
        ball = self._ball
        vx, vy = ball.linearVelocity
        drag = -self.ball_drag * math.hypot(vx, vy)
        ball.ApplyForce((drag * vx, drag * vy), ball.position, True)
        self._world.Step(self.dt, VELOCITY_ITERATIONS, POSITION_ITERATIONS)
        self._world.ClearForces()

    def _check_ball_in_field(self) -> None:
        # The ball stays in play as in the original; only the info reports that it left the field.
        x = self._ball.position[0]
        if x < self.field_x[0] or x > self.field_x[1]:
            self._ball_left_field = True

    def _link_angles(self) -> tuple[float, float, float]:
        # Absolute angles from the joints' relative ones (the ground does not turn).
        a0 = self._joints[0].angle
        a1 = a0 + self._joints[1].angle
        return a0, a1, a1 + self._joints[2].angle

    def _link_angular_velocities(self) -> tuple[float, float, float]:
        w0 = self._joints[0].speed
        w1 = w0 + self._joints[1].speed
        return w0, w1, w1 + self._joints[2].speed

    def _ball_state(self) -> tuple[float, float, float, float, float]:
        ball = self._ball
        (x, y), (vx, vy) = ball.position, ball.linearVelocity
        return x, y, vx, vy, ball.angularVelocity

    def _link_corners(self) -> list[list[tuple[float, float]]]:
        corners = []
        for body in self._links:
            shape = body.fixtures[0].shape
            world = (body.GetWorldPoint(vertex) for vertex in shape.vertices)
            corners.append([(float(point[0]), float(point[1])) for point in world])
        return corners

    def _info(self, is_success: bool) -> dict[str, Any]:
        return {**super()._info(is_success), "ball_out": self._ball_left_field}


def _bounce_listener(env: Tennis2DBox2DEnv) -> Any:
    """
    A Box2D contact listener that counts the ball-ground contacts beginning during a step (so at most one bounce
    per step, as the original counted) and the racket's hits. Defined here because Box2D is imported lazily.

    :param env: the env whose ball, ground and racket it watches
    :return: the listener
    """

    class BounceListener(env._box2d.b2ContactListener):  # type: ignore[name-defined, misc]
        def BeginContact(self, contact: Any) -> None:
            bodies = (contact.fixtureA.body, contact.fixtureB.body)
            if env._ball not in bodies:
                return
            if env._ground in bodies:
                env._bounces_this_step = 1
            elif env._links[2] in bodies:
                env._racket_hits += 1

    return BounceListener()
