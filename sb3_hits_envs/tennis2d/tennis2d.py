"""Tennis2D-v1: a 3-joint planar robot arm has to return a tennis ball onto a target zone (pymunk physics)."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pymunk
from gymnasium import spaces

from sb3_hits_envs.core import SubgoalRenderMixin, SubgoalSpec
from sb3_hits_envs.hierarchy_wrappers import INTERRUPT_SUBGOAL_KEY


def second_bounce_goals(achieved_goal: np.ndarray) -> np.ndarray:
    """
    Which achieved goals the higher levels' HER may use: only those at the ball's second bounce (the paper's
    choice for Tennis2D, since goals are second-bounce positions).

    :param achieved_goal: shape ``(..., 4)``
    :return: boolean mask of shape ``(...)``
    """
    return np.asarray(achieved_goal)[..., 2] > 0.5


# Collision types of the shapes that callbacks react to.
_BALL, _GROUND, _RACKET = 1, 2, 3
# Shapes sharing this group never collide: the two rods and the ball (the ball only meets racket and ground).
_NO_CONTACT_GROUP = 1


class Tennis2DEnv(SubgoalRenderMixin, gym.Env):
    """
    Tennis in 2-D: a ball is shot from the right towards a robot arm standing at x = 1 m; the arm has to hit
    it so that its *second* bounce on the ground lands within ±0.4 m of a target drawn uniformly in [3, 6] m.

    Physics (pymunk, replacing the original's Box2D): steps of 10 ms (``n_substeps`` pymunk steps each, since
    pymunk has no continuous collision detection for the fast ball), gravity -8 m/s², ground top at y = 0,
    quadratic air drag ``-5e-7·|v|·v`` on the ball. The arm has two rods (0.5 m × 0.05 m, density 0.1, joint
    limits ±0.7π) and a racket (0.5 m × 0.03 m, density 0.1, restitution 0.75, limit ±0.3π) joined by revolute
    joints; joint angle 0 points straight up, positive is counter-clockwise. An action is the relative torque
    on each joint, scaled by the maximum torques (0.14, 0.07, 0.03) N·m (applied, as in the original, by a
    joint motor aiming at an unreachable speed with its torque capped). Every robot body has linear damping 0.1
    and angular damping 4.4, applied per body as Box2D does (``v ← v / (1 + dt·c)`` once per 10 ms; pymunk only
    has a global damping). The ball (radius 0.05 m, density 0.01, restitution 0.9) collides with the ground
    and the racket only. Material constants are combined with Box2D's rules (restitution = max, friction =
    geometric mean, 0.2 everywhere) rather than pymunk's products.

    Ball gun at reset: x = 6 m, height N(1.2, 0.1) (at least 0.2 m), speed N(5.4, 0.2), elevation angle
    U(-0.1π, 0.1π), flying towards the robot (negative x), spin N(0, 5) rad/s. The arm starts at rest with joint
    angles (0.25π, -0.5π, 0).

    Observation (14 entries, float32):

    ====  ==========================================================================
    0-2   joint angles / (1.3 · joint limit), clipped to [-1, 1]
    3-5   joint angular velocities / 8, clipped to [-1, 1]
    6-7   ball position x / 6, y / 6
    8-9   ball velocity vx / 5.4, vy / 5.4
    10    ball spin (angular velocity) / 5
    11    1 if the ball has bounced on the ground at least once, else 0
    12    1 only during the step in which the ball touches the ground for the second time
    13    1 if the ball has bounced at least twice
    ====  ==========================================================================

    Goals: ``achieved_goal = [(ball_x - 3) / 3, obs[11], obs[12], obs[13]]`` and
    ``desired_goal = [U(0, 1), 1, 1, 1]``. Success (reward 0, episode terminated) when the flags match and
    ``3 · |achieved[0] - desired[0]| ≤ 0.4``, i.e. at the step of the second bounce, within 0.4 m of the target.
    Otherwise the reward is -1.

    Failures do not end the episode (ending early would reward failing fast under -1 per step); the episode
    runs on to the time limit T = 500 of the registered ``TimeLimit``:

    - a second bounce outside the target zone: the episode continues with reward -1; later bounces are counted
      (``info["n_bounces"]``) but never raise flag 12 again, so the episode can no longer succeed;
    - the ball leaving the field (its center outside x ∈ [-1, 8] m, e.g. missed and rolled behind the robot or
      smashed far beyond the target range): the ball is taken out of the simulation, its observation stays at
      the exit position with zero velocity and spin, no further bounces are counted and ``info["ball_out"]`` is
      True; the episode continues until T with reward -1.

    Subgoal space: the 6 arm entries (joint angles and angular velocities, observation indices 0-5) in their
    normalized units, bounds [-1, 1]⁶, one group per dimension with threshold 0.2. The lower level observes only
    these entries.

    :param render_mode: ``None``, ``"human"`` (matplotlib window) or ``"rgb_array"``
    :param n_substeps: pymunk steps per 10 ms env step; 4 keeps the ball from tunnelling through the thin racket
        at relative speeds up to about 25 m/s
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    # Timing and world.
    dt = 0.01
    gravity = -8.0
    field_x = (-1.0, 8.0)
    # Robot.
    base_x = 1.0
    rod_length = 0.5
    rod_width = 0.05
    rod_density = 0.1
    rod_limit = 0.7 * math.pi
    racket_width = 0.5
    racket_thickness = 0.03
    racket_density = 0.1
    racket_restitution = 0.75
    racket_limit = 0.3 * math.pi
    max_torques = (0.14, 0.07, 0.03)
    linear_damping = 0.1
    angular_damping = 4.4
    initial_joint_angles = (0.25 * math.pi, -0.5 * math.pi, 0.0)
    # Ball and ball gun.
    ball_radius = 0.05
    ball_density = 0.01
    ball_restitution = 0.9
    ball_drag = 5e-7
    gun_x = 6.0
    gun_height = (1.2, 0.1)
    gun_min_height = 0.2
    gun_speed = (5.4, 0.2)
    gun_angle = (-0.1 * math.pi, 0.1 * math.pi)
    gun_spin_std = 5.0
    friction = 0.2
    _MOTOR_SPEED = 200.0  # rad/s, never reached: the motor always pushes with its full (capped) torque
    # Observation scales and goal.
    joint_safety_factor = 1.3
    max_angular_velocity = 8.0
    position_scale = 6.0
    velocity_scale = 5.4
    spin_scale = 5.0
    goal_min = 3.0
    goal_max = 6.0
    goal_half_width = 0.4

    def __init__(self, render_mode: str | None = None, n_substeps: int = 4) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}."
            )
        if n_substeps < 1:
            raise ValueError(f"n_substeps must be at least 1, got {n_substeps}.")
        self.render_mode = render_mode
        self.n_substeps = int(n_substeps)
        self._h = self.dt / self.n_substeps
        self._linear_factor = 1.0 / (1.0 + self.dt * self.linear_damping)
        self._angular_factor = 1.0 / (1.0 + self.dt * self.angular_damping)
        ball_mass = self.ball_density * math.pi * self.ball_radius**2
        self._drag_per_step = self.ball_drag * self.dt / ball_mass
        self._limits = np.array([self.rod_limit, self.rod_limit, self.racket_limit])
        self._angle_scale_tuple = tuple(float(v) for v in 1.0 / (self.joint_safety_factor * self._limits))

        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        inf = np.inf
        obs_low = np.array([-1.0] * 6 + [-inf] * 5 + [0.0] * 3, dtype=np.float32)
        obs_high = np.array([1.0] * 6 + [inf] * 5 + [1.0] * 3, dtype=np.float32)
        goal_low = np.array([-inf, 0.0, 0.0, 0.0], dtype=np.float32)
        goal_high = np.array([inf, 1.0, 1.0, 1.0], dtype=np.float32)
        self.observation_space = spaces.Dict(
            {
                "observation": spaces.Box(obs_low, obs_high, dtype=np.float32),
                "achieved_goal": spaces.Box(goal_low, goal_high, dtype=np.float32),
                "desired_goal": spaces.Box(goal_low, goal_high, dtype=np.float32),
            }
        )
        self.subgoal_spec = SubgoalSpec(
            space=spaces.Box(-1.0, 1.0, shape=(6,), dtype=np.float32),
            thresholds=[0.2] * 6,
            indices=list(range(6)),
            low_observation_indices=list(range(6)),
        )
        self.hindsight_goal_filter = second_bounce_goals
        # Steps set ``info["interrupt_subgoal"]`` at the second bounce (see `step`).
        self.interrupts_subgoals = True

        self._desired_goal = np.array([0.5, 1.0, 1.0, 1.0], dtype=np.float32)
        self._n_bounces = 0
        self._bounces_this_step = 0
        self._racket_hits = 0
        self._ball_out = False
        self._frozen_ball_position = (0.0, 0.0)
        self._steps = 0
        self._window: Any = None
        self._build_space()

    # ------------------------------------------------------------------ physics set-up
    def _build_space(self) -> None:
        """Create a fresh pymunk space (rebuilt at every reset, so no contact cache survives an episode)."""
        space = pymunk.Space()
        space.gravity = (0.0, self.gravity)
        space.iterations = 10
        # The default slop (0.1) is two ball radii here: allow only 1 mm of overlap.
        space.collision_slop = 0.001
        shape_friction = math.sqrt(self.friction)  # pymunk multiplies frictions: sqrt·sqrt = Box2D's 0.2

        ground_body = space.static_body
        ground = pymunk.Poly(ground_body, [(-9.0, -20.0), (15.0, -20.0), (15.0, 0.0), (-9.0, 0.0)])
        ground.elasticity = 1.0  # the pair's restitution is then the other shape's own (Box2D's max with 0)
        ground.friction = shape_friction
        ground.collision_type = _GROUND
        space.add(ground)

        no_contact = pymunk.ShapeFilter(group=_NO_CONTACT_GROUP)
        length, width = self.rod_length, self.rod_width
        self._rods: list[pymunk.Body] = []
        for _ in range(2):
            mass = self.rod_density * length * width
            body = pymunk.Body(mass, mass * (length**2 + width**2) / 12.0)
            shape = pymunk.Poly.create_box(body, (width, length))
            shape.friction = shape_friction
            shape.elasticity = 0.0
            shape.filter = no_contact
            space.add(body, shape)
            self._rods.append(body)
        mass = self.racket_density * self.racket_width * self.racket_thickness
        self._racket = pymunk.Body(mass, mass * (self.racket_width**2 + self.racket_thickness**2) / 12.0)
        racket_shape = pymunk.Poly.create_box(self._racket, (self.racket_width, self.racket_thickness))
        racket_shape.friction = shape_friction
        racket_shape.elasticity = self.racket_restitution
        racket_shape.collision_type = _RACKET
        space.add(self._racket, racket_shape)
        self._racket_shape = racket_shape
        self._links = (self._rods[0], self._rods[1], self._racket)

        # Revolute joints: a pivot at the lower end of each link plus a limit on the relative angle.
        self._place_robot(np.asarray(self.initial_joint_angles))
        parents = (ground_body, self._rods[0], self._rods[1])
        self._motors: list[pymunk.SimpleMotor] = []
        joint_points = self._joint_points(np.asarray(self.initial_joint_angles))
        for parent, child, point, limit in zip(parents, self._links, joint_points, self._limits):
            pivot = pymunk.PivotJoint(parent, child, point)
            pivot.collide_bodies = False
            rotary = pymunk.RotaryLimitJoint(parent, child, -float(limit), float(limit))
            rotary.collide_bodies = False
            motor = pymunk.SimpleMotor(parent, child, 0.0)
            motor.max_force = 0.0
            motor.collide_bodies = False
            space.add(pivot, rotary, motor)
            self._motors.append(motor)

        ball_mass = self.ball_density * math.pi * self.ball_radius**2
        self._ball = pymunk.Body(ball_mass, pymunk.moment_for_circle(ball_mass, 0.0, self.ball_radius))
        ball_shape = pymunk.Circle(self._ball, self.ball_radius)
        ball_shape.elasticity = self.ball_restitution
        ball_shape.friction = shape_friction
        ball_shape.collision_type = _BALL
        ball_shape.filter = no_contact
        space.add(self._ball, ball_shape)
        self._ball_shape = ball_shape

        space.on_collision(_BALL, _GROUND, begin=self._on_ball_ground)
        space.on_collision(_BALL, _RACKET, begin=self._on_ball_racket_begin, pre_solve=self._on_ball_racket)
        self._space = space

    def _on_ball_ground(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        """Count a bounce whenever the ball starts touching the ground."""
        self._bounces_this_step += 1

    def _on_ball_racket_begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        """Count hits and use Box2D's restitution rule (max of both shapes, not pymunk's product)."""
        self._racket_hits += 1
        arbiter.restitution = max(self.ball_restitution, self.racket_restitution)

    def _on_ball_racket(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: Any) -> None:
        """Keep Box2D's restitution rule on every step of a contact (pymunk recomputes it each step)."""
        arbiter.restitution = max(self.ball_restitution, self.racket_restitution)

    def _joint_points(self, joint_angles: np.ndarray) -> list[tuple[float, float]]:
        """World positions of the three joints for the given joint angles."""
        points = [(self.base_x, 0.0)]
        absolute = 0.0
        for angle in joint_angles[:2]:
            absolute += float(angle)
            x, y = points[-1]
            points.append((x - self.rod_length * math.sin(absolute), y + self.rod_length * math.cos(absolute)))
        return points

    def _link_poses(self, joint_angles: np.ndarray) -> list[tuple[tuple[float, float], float]]:
        """Centre and world angle of rod 0, rod 1 and the racket for the given joint angles (forward kinematics)."""
        points = self._joint_points(joint_angles)
        absolute = np.cumsum(joint_angles)
        offsets = (0.5 * self.rod_length, 0.5 * self.rod_length, 0.5 * self.racket_thickness)
        return [
            ((x - offset * math.sin(angle), y + offset * math.cos(angle)), float(angle))
            for (x, y), angle, offset in zip(points, absolute, offsets)
        ]

    def _place_robot(self, joint_angles: np.ndarray) -> None:
        """Put the links at the given joint angles, at rest."""
        for body, (position, angle) in zip(self._links, self._link_poses(joint_angles)):
            body.angle = angle
            body.position = position
            body.velocity = (0.0, 0.0)
            body.angular_velocity = 0.0

    # ------------------------------------------------------------------ engine hooks (pymunk)
    def _shoot_ball(self, position: tuple[float, float], velocity: tuple[float, float], spin: float) -> None:
        """Put the ball at the gun with the drawn velocity and spin."""
        self._ball.position = position
        self._ball.angle = 0.0
        self._ball.velocity = velocity
        self._ball.angular_velocity = spin

    def _advance(self, relative_torques: list[float]) -> None:
        """
        Simulate 10 ms: torques, drag, the pymunk substeps and Box2D's damping; ``_on_ball_ground`` counts bounces.

        :param relative_torques: the action, clipped to [-1, 1] per joint
        """
        # Torque control as in the original: a motor aiming at an unreachable speed, capped at the wanted torque.
        for motor, relative, max_torque in zip(self._motors, relative_torques, self.max_torques):
            motor.max_force = abs(relative) * max_torque
            motor.rate = -self._MOTOR_SPEED if relative > 0.0 else self._MOTOR_SPEED  # pymunk: rate = w_a - w_b
        ball = self._ball
        if not self._ball_out:
            # Air drag as one velocity change per 10 ms (Box2D applied it as a force for one step).
            vx, vy = ball.velocity
            factor = 1.0 - self._drag_per_step * math.hypot(vx, vy)
            ball.velocity = (vx * factor, vy * factor)
        space, h = self._space, self._h
        for _ in range(self.n_substeps):
            space.step(h)
        # Box2D's damping v <- v / (1 + dt·c), once per 10 ms step like the original.
        lin_f, ang_f = self._linear_factor, self._angular_factor
        for body in self._links:
            vx, vy = body.velocity
            body.velocity = (vx * lin_f, vy * lin_f)
            body.angular_velocity = body.angular_velocity * ang_f

    def _check_ball_in_field(self) -> None:
        """Take a ball whose centre left the field out of the simulation (its observation stays where it left)."""
        x, y = self._ball.position
        if x < self.field_x[0] or x > self.field_x[1]:
            self._ball_out = True
            self._frozen_ball_position = (float(x), float(y))
            self._space.remove(self._ball, self._ball_shape)

    def _link_angles(self) -> tuple[float, float, float]:
        """World angles of rod 0, rod 1 and the racket."""
        rod0, rod1, racket = self._links
        return rod0.angle, rod1.angle, racket.angle

    def _link_angular_velocities(self) -> tuple[float, float, float]:
        """World angular velocities of rod 0, rod 1 and the racket."""
        rod0, rod1, racket = self._links
        return rod0.angular_velocity, rod1.angular_velocity, racket.angular_velocity

    def _ball_state(self) -> tuple[float, float, float, float, float]:
        """The ball's x, y, vx, vy and spin."""
        (x, y), (vx, vy) = self._ball.position, self._ball.velocity
        return x, y, vx, vy, self._ball.angular_velocity

    def _link_corners(self) -> list[list[tuple[float, float]]]:
        """World corners of the rods' and the racket's simulated shapes."""
        corners = []
        for body in self._links:
            shape = next(iter(body.shapes))
            world = (body.local_to_world(vertex) for vertex in shape.get_vertices())
            corners.append([(float(point.x), float(point.y)) for point in world])
        return corners

    # ------------------------------------------------------------------ gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """
        Shoot a new ball, put the arm back at rest in its initial pose and draw a new target.

        :param seed: seed of ``self.np_random``
        :param options: unused
        :return: observation dict and info
        """
        super().reset(seed=seed)
        self._clear_shown_subgoal()
        self._build_space()
        rng = self.np_random
        height = max(rng.normal(*self.gun_height), self.gun_min_height)
        speed = rng.normal(*self.gun_speed)
        angle = rng.uniform(*self.gun_angle)
        spin = rng.normal(0.0, self.gun_spin_std)
        velocity = (-float(speed) * math.cos(angle), float(speed) * math.sin(angle))
        self._shoot_ball((self.gun_x, float(height)), velocity, float(spin))
        self._desired_goal = np.array([rng.uniform(0.0, 1.0), 1.0, 1.0, 1.0], dtype=np.float32)
        self._n_bounces = 0
        self._bounces_this_step = 0
        self._racket_hits = 0
        self._ball_out = False
        self._steps = 0
        observation = self._observe(bouncing_second_time=False)
        if self.render_mode == "human":
            self.render()
        return observation, self._info(is_success=False)

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """
        Apply the joint torques for 10 ms.

        :param action: relative torques in [-1, 1]³ (clipped)
        :return: observation dict, reward (0 success, -1 otherwise), terminated (success), truncated (always False;
            the registered TimeLimit truncates), info with ``is_success``, ``n_bounces``, ``racket_hits``, ``ball_out``
            and ``interrupt_subgoal`` (the ball bounces for the second time: hierarchies end their current subgoal)
        """
        relative_torques = [min(max(float(relative), -1.0), 1.0) for relative in np.asarray(action).reshape(3)]
        self._bounces_this_step = 0
        self._advance(relative_torques)
        self._steps += 1
        self._tick_shown_subgoal()

        bouncing_second_time = False
        if self._bounces_this_step and not self._ball_out:
            before = self._n_bounces
            self._n_bounces += self._bounces_this_step
            bouncing_second_time = before < 2 <= self._n_bounces
        if not self._ball_out:
            self._check_ball_in_field()
        observation = self._observe(bouncing_second_time)
        is_success = self._is_success(observation["achieved_goal"])
        reward = 0.0 if is_success else -1.0
        if self.render_mode == "human":
            self.render()
        info = self._info(is_success)
        # The second bounce decides the episode: the hierarchy ends its current subgoal there, so that one
        # higher-level transition ends at the only achieved goal its hindsight goals may use.
        info[INTERRUPT_SUBGOAL_KEY] = bouncing_second_time
        return observation, reward, is_success, False, info

    def _observe(self, bouncing_second_time: bool) -> dict[str, np.ndarray]:
        """Assemble the observation dict from the simulation state (plain floats first: cheaper than NumPy)."""
        (a0, a1, a2), (w0, w1, w2) = self._link_angles(), self._link_angular_velocities()
        s0, s1, s2 = self._angle_scale_tuple
        inv_w = 1.0 / self.max_angular_velocity
        if self._ball_out:
            x, y = self._frozen_ball_position
            vx = vy = spin = 0.0
        else:
            x, y, vx, vy, spin = self._ball_state()
        bounced_once = 1.0 if self._n_bounces >= 1 else 0.0
        bouncing_now = 1.0 if bouncing_second_time else 0.0
        bounced_twice = 1.0 if self._n_bounces >= 2 else 0.0
        values = [
            a0 * s0,
            (a1 - a0) * s1,
            (a2 - a1) * s2,
            w0 * inv_w,
            (w1 - w0) * inv_w,
            (w2 - w1) * inv_w,
        ]
        values = [-1.0 if v < -1.0 else (1.0 if v > 1.0 else v) for v in values]
        values += [
            x / self.position_scale,
            y / self.position_scale,
            vx / self.velocity_scale,
            vy / self.velocity_scale,
            spin / self.spin_scale,
            bounced_once,
            bouncing_now,
            bounced_twice,
        ]
        achieved = [(x - self.goal_min) / (self.goal_max - self.goal_min), bounced_once, bouncing_now, bounced_twice]
        return {
            "observation": np.array(values, dtype=np.float32),
            "achieved_goal": np.array(achieved, dtype=np.float32),
            "desired_goal": self._desired_goal.copy(),
        }

    def _is_success(self, achieved_goal: np.ndarray) -> bool:
        """Scalar version of the success test in ``compute_reward`` (the env step's hot path)."""
        if achieved_goal[2] < 0.5 or achieved_goal[1] < 0.5 or achieved_goal[3] < 0.5:
            return False
        distance = abs(float(achieved_goal[0]) - float(self._desired_goal[0])) * (self.goal_max - self.goal_min)
        return distance <= self.goal_half_width + 1e-6

    def _info(self, is_success: bool) -> dict[str, Any]:
        return {
            "is_success": bool(is_success),
            "n_bounces": self._n_bounces,
            "racket_hits": self._racket_hits,
            "ball_out": self._ball_out,
        }

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any = None
    ) -> np.ndarray | float:
        """
        0 where the second bounce lands within 0.4 m of the target, -1 elsewhere (vectorised).

        :param achieved_goal: shape ``(4,)`` or ``(n, 4)``
        :param desired_goal: same shape
        :param info: unused
        :return: float for single goals, array of shape ``(n,)`` for batches
        """
        achieved = np.asarray(achieved_goal, dtype=np.float64)
        desired = np.asarray(desired_goal, dtype=np.float64)
        flags_match = np.all(np.abs(achieved[..., 1:] - desired[..., 1:]) < 0.5, axis=-1)
        # Small tolerance so that float32 rounding of the stored goals does not flip a boundary case.
        distance = np.abs(achieved[..., 0] - desired[..., 0]) * (self.goal_max - self.goal_min)
        success = flags_match & (distance <= self.goal_half_width + 1e-6)
        reward = np.where(success, 0.0, -1.0)
        return float(reward) if reward.ndim == 0 else reward.astype(np.float32)

    # ------------------------------------------------------------------ rendering
    _VIEW_X = (-1.0, 8.0)
    _VIEW_Y = (-0.3, 2.7)
    _PX_PER_M = 100

    def _to_px(self, x: float, y: float) -> tuple[float, float]:
        return ((x - self._VIEW_X[0]) * self._PX_PER_M, (self._VIEW_Y[1] - y) * self._PX_PER_M)

    def _link_polygons(self, joint_angles: np.ndarray) -> list[list[tuple[float, float]]]:
        """Corner points (world) of the rods and racket for a joint configuration (forward kinematics)."""
        points = self._joint_points(joint_angles)
        absolute = np.cumsum(joint_angles)
        polygons = []
        dims = (
            (self.rod_width, self.rod_length),
            (self.rod_width, self.rod_length),
            (self.racket_width, self.racket_thickness),
        )
        for (x, y), angle, (w, length) in zip(points, absolute, dims):
            up = (-math.sin(angle), math.cos(angle))
            side = (math.cos(angle), math.sin(angle))
            corners = []
            for s, u in ((-0.5, 0.0), (0.5, 0.0), (0.5, 1.0), (-0.5, 1.0)):
                corners.append((x + s * w * side[0] + u * length * up[0], y + s * w * side[1] + u * length * up[1]))
            polygons.append(corners)
        return polygons

    def _subgoal_racket_velocity(self, joint_angles: np.ndarray, joint_velocities: np.ndarray) -> tuple[float, float]:
        """Velocity of the racket center implied by joint velocities (planar serial chain)."""
        points = self._joint_points(joint_angles)
        total = float(np.sum(joint_angles))
        x2, y2 = points[2]
        cx = x2 - 0.5 * self.racket_thickness * math.sin(total)
        cy = y2 + 0.5 * self.racket_thickness * math.cos(total)
        vx = vy = 0.0
        for (px, py), qdot in zip(points, joint_velocities):
            vx -= qdot * (cy - py)
            vy += qdot * (cx - px)
        return vx, vy

    def render(self) -> np.ndarray | None:
        """
        Draw ground, target zone, arm, racket, ball and the shown subgoal (a ghost arm plus a bar for the time left).

        :return: an RGB array of shape (300, 900, 3) in ``rgb_array`` mode, else ``None``
        """
        if self.render_mode is None:
            gym.logger.warn("Calling render() without a render_mode; pass render_mode='rgb_array' or 'human'.")
            return None
        frame = self._draw_frame()
        if self.render_mode == "rgb_array":
            return frame
        import matplotlib.pyplot as plt

        if self._window is None:
            plt.ion()
            figure, axis = plt.subplots(figsize=(frame.shape[1] / 100, frame.shape[0] / 100))
            axis.set_axis_off()
            figure.subplots_adjust(0, 0, 1, 1)
            self._window = (figure, axis.imshow(frame))
        self._window[1].set_data(frame)
        self._window[0].canvas.draw_idle()
        plt.pause(1.0 / self.metadata["render_fps"])
        return None

    def _draw_frame(self) -> np.ndarray:
        from PIL import Image, ImageDraw

        width = int((self._VIEW_X[1] - self._VIEW_X[0]) * self._PX_PER_M)
        height = int((self._VIEW_Y[1] - self._VIEW_Y[0]) * self._PX_PER_M)
        image = Image.new("RGB", (width, height), (255, 255, 255))
        draw = ImageDraw.Draw(image, "RGBA")
        to_px = self._to_px
        # Ground and the target zone on it; a thin mark at x = 3 where the target range starts.
        draw.rectangle([to_px(self._VIEW_X[0], 0.0), (width, height)], fill=(179, 156, 130))
        target = self.goal_min + float(self._desired_goal[0]) * (self.goal_max - self.goal_min)
        left, right = target - self.goal_half_width, target + self.goal_half_width
        draw.rectangle([to_px(left, 0.05), to_px(right, -0.05)], fill=(51, 178, 0))
        draw.line([to_px(self.goal_min, 0.0), to_px(self.goal_min, 0.15)], fill=(90, 90, 90), width=2)

        # Ghost arm at the shown subgoal (joint angles, and the racket velocity as an arrow).
        if self._shown_subgoal is not None and self._shown_subgoal.shape == (6,):
            sub = np.clip(self._shown_subgoal, -1.0, 1.0)
            angles = sub[:3] * self.joint_safety_factor * self._limits
            velocities = sub[3:] * self.max_angular_velocity
            for polygon in self._link_polygons(angles):
                draw.polygon([to_px(*p) for p in polygon], fill=(40, 110, 255, 90), outline=(40, 110, 255, 200))
            total = float(np.sum(angles))
            x2, y2 = self._joint_points(angles)[2]
            center = (
                x2 - 0.5 * self.racket_thickness * math.sin(total),
                y2 + 0.5 * self.racket_thickness * math.cos(total),
            )
            vx, vy = self._subgoal_racket_velocity(angles, velocities)
            tip = (center[0] + 0.1 * vx, center[1] + 0.1 * vy)
            draw.line([to_px(*center), to_px(*tip)], fill=(40, 110, 255, 200), width=2)
            if self._shown_subgoal_time_left is not None:
                time_left = self._shown_subgoal_time_left
                bar = max(0.0, min(time_left, 100.0)) * 3.0
                draw.rectangle([10, 10, 10 + bar, 20], fill=(40, 110, 255, 200))
                draw.text((10, 24), f"subgoal due in {time_left:.0f} steps", fill=(40, 110, 255))

        # Arm and racket from the simulated bodies.
        for corners, color in zip(self._link_corners(), ((200, 200, 200), (200, 200, 200), (204, 0, 0))):
            draw.polygon([to_px(*corner) for corner in corners], fill=color, outline=(60, 60, 60))
        for x, y in self._joint_points(self._current_joint_angles()):
            r = 0.025 * self._PX_PER_M
            px, py = to_px(x, y)
            draw.ellipse([px - r, py - r, px + r, py + r], fill=(77, 77, 77))

        # Ball.
        if self._ball_out:
            bx, by = self._frozen_ball_position
        else:
            bx, by = self._ball_state()[:2]
        r = self.ball_radius * self._PX_PER_M
        px, py = to_px(bx, by)
        draw.ellipse([px - r, py - r, px + r, py + r], fill=(77, 77, 77), outline=(204, 204, 204))
        draw.text((width - 150, 10), f"step {self._steps}  bounces {self._n_bounces}", fill=(0, 0, 0))
        return np.asarray(image, dtype=np.uint8)

    def _current_joint_angles(self) -> np.ndarray:
        a0, a1, a2 = self._link_angles()
        return np.array([a0, a1 - a0, a2 - a1])

    def close(self) -> None:
        """Close the human-mode window."""
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window[0])
            self._window = None
