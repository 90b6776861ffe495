"""Tests of Tennis2D-v1 (SPEC §3.3)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_hits_envs  # noqa: F401  (registers the env ids)
from sb3_hits_envs.tennis2d import Tennis2DEnv

E = Tennis2DEnv
LIMITS = np.array([E.rod_limit, E.rod_limit, E.racket_limit])
BASE = np.array([E.base_x, 0.0])
# Distance between the racket's center and the ball's center at contact with the racket face.
CONTACT_OFFSET = 0.5 * E.racket_thickness + E.ball_radius


def _up(angle: float) -> np.ndarray:
    """Unit vector of a link at absolute angle ``angle`` (0 = straight up, counter-clockwise positive)."""
    return np.array([-math.sin(angle), math.cos(angle)])


def _link_geometry(q: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Joint positions and link centers (rod, rod, racket) for joint angles q."""
    absolute = np.cumsum(q)
    joints = [BASE, BASE + E.rod_length * _up(absolute[0])]
    joints.append(joints[1] + E.rod_length * _up(absolute[1]))
    offsets = (0.5 * E.rod_length, 0.5 * E.rod_length, 0.5 * E.racket_thickness)
    centers = [joint + offset * _up(angle) for joint, offset, angle in zip(joints, offsets, absolute)]
    return joints, centers


def _jacobian(point: np.ndarray, joints: list[np.ndarray], n_joints: int) -> np.ndarray:
    """2×3 Jacobian of a point moving with link ``n_joints - 1`` (planar serial chain)."""
    jacobian = np.zeros((2, 3))
    for k in range(n_joints):
        jacobian[:, k] = (-(point[1] - joints[k][1]), point[0] - joints[k][0])
    return jacobian


def _arm_dynamics(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mass matrix, damping matrix and gravity torques of the arm in joint space (the env's parameters)."""
    rod_mass = E.rod_density * E.rod_length * E.rod_width
    racket_mass = E.racket_density * E.racket_width * E.racket_thickness
    masses = (rod_mass, rod_mass, racket_mass)
    inertias = (
        rod_mass * (E.rod_length**2 + E.rod_width**2) / 12,
        rod_mass * (E.rod_length**2 + E.rod_width**2) / 12,
        racket_mass * (E.racket_width**2 + E.racket_thickness**2) / 12,
    )
    joints, centers = _link_geometry(q)
    mass_matrix, damping, gravity = np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(3)
    for i in range(3):
        jv = _jacobian(centers[i], joints, i + 1)
        jw = np.array([1.0 if k <= i else 0.0 for k in range(3)])
        mass_matrix += masses[i] * jv.T @ jv + inertias[i] * np.outer(jw, jw)
        damping += E.linear_damping * masses[i] * jv.T @ jv + E.angular_damping * inertias[i] * np.outer(jw, jw)
        gravity += masses[i] * -E.gravity * jv[1]
    return mass_matrix, damping, gravity


def _racket_ik(center: np.ndarray, racket_angle: float, elbow: float) -> np.ndarray | None:
    """Joint angles placing the racket center at ``center`` with absolute racket angle, or None if out of reach."""
    wrist = center - 0.5 * E.racket_thickness * _up(racket_angle)
    delta = wrist - BASE
    reach = math.hypot(*delta)
    if not 0.2 < reach < 2 * E.rod_length * 0.97:
        return None
    direction = math.atan2(-delta[0], delta[1])
    half = math.acos(reach / (2 * E.rod_length))
    q = np.array([direction + elbow * half, -2 * elbow * half, 0.0])
    q[2] = racket_angle - q[0] - q[1]
    return q if np.all(np.abs(q) < 0.9 * LIMITS) else None


def _landing_x(position: np.ndarray, velocity: np.ndarray) -> float:
    """Where a ball leaving ``position`` with ``velocity`` touches the ground (no drag)."""
    g = -E.gravity
    height = position[1] - E.ball_radius
    flight = (velocity[1] + math.sqrt(velocity[1] ** 2 + 2 * g * height)) / g
    return float(position[0] + velocity[0] * flight)


class ScriptedSwing:
    """
    Returns the ball after its first bounce (tests only; uses the observation and the desired goal).

    Once the ball has bounced, it predicts the ball's flight and picks the first point that the racket can reach
    at least ``min_lead`` s ahead. For that point it searches a racket-face direction and a racket speed along the
    face normal that reflect the ball (restitution 0.9, heavy racket) onto the target (aimed ``aim_beyond`` m
    long, which makes up for the speed lost to tracking errors and the ball's spin), solves the arm's inverse
    kinematics for the racket pose and the joint velocities for the racket speed, and tracks a joint trajectory
    that accelerates from rest to those velocities at the hit time with a computed-torque controller (the arm's
    own mass matrix, damping and gravity). It replans every step while the ball approaches, so the hit follows
    the latest prediction.
    """

    face_angles = np.radians(np.arange(15.0, 76.0, 5.0))
    racket_speeds = np.arange(0.0, 4.01, 0.25)

    def __init__(
        self,
        omega: float = 35.0,
        accelerate: float = 0.2,
        follow_through: float = 0.08,
        min_lead: float = 0.12,
        aim_beyond: float = 0.25,
    ) -> None:
        self.kp, self.kd = omega**2, 2.0 * omega  # critically damped error dynamics
        self.accelerate, self.follow_through = accelerate, follow_through
        self.min_lead, self.aim_beyond = min_lead, aim_beyond
        self.ready = np.asarray(E.initial_joint_angles)
        self.plan: tuple[np.ndarray, np.ndarray, float] | None = None
        self.time = 0.0
        self._q_previous: np.ndarray | None = None

    def _shot(self, point: np.ndarray, v_in: np.ndarray, target: float) -> tuple[float, float] | None:
        """(face normal angle, racket speed) that lands the ball closest to the target (slower swings preferred)."""
        best, best_cost = None, math.inf
        for angle in self.face_angles:
            normal = np.array([math.cos(angle), math.sin(angle)])
            for speed in self.racket_speeds:
                approach = (v_in - speed * normal) @ normal
                if approach >= 0.0:
                    continue
                v_out = v_in - (1.0 + E.ball_restitution) * approach * normal
                if v_out[0] <= 0.0:
                    continue
                cost = abs(_landing_x(point, v_out) - target) + 0.02 * speed
                if cost < best_cost:
                    best, best_cost = (float(angle), float(speed)), cost
        return best

    def _make_plan(self, o: np.ndarray, target: float, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, float] | None:
        x, y = o[6] * E.position_scale, o[7] * E.position_scale
        vx, vy = o[8] * E.velocity_scale, o[9] * E.velocity_scale
        g = -E.gravity
        for k in range(1, 150):
            lead = 0.01 * k
            point = np.array([x + vx * lead, y + vy * lead - 0.5 * g * lead**2])
            if point[1] < E.ball_radius or point[0] < BASE[0]:
                return None
            if lead < self.min_lead or not 0.45 <= math.hypot(*(point - BASE)) <= 0.92 + CONTACT_OFFSET:
                continue
            shot = self._shot(point, np.array([vx, vy - g * lead]), target)
            if shot is None:
                continue
            angle, speed = shot
            normal = np.array([math.cos(angle), math.sin(angle)])
            center = point - CONTACT_OFFSET * normal
            poses = [p for p in (_racket_ik(center, angle - math.pi / 2, e) for e in (1.0, -1.0)) if p is not None]
            if not poses:
                continue
            q_hit = min(poses, key=lambda pose: float(np.abs(pose - q).sum()))
            joints, centers = _link_geometry(q_hit)
            jacobian = np.vstack([_jacobian(centers[2], joints, 3), np.ones(3)])
            qd_hit = np.linalg.solve(jacobian, np.array([speed * normal[0], speed * normal[1], 0.0]))
            if np.max(np.abs(qd_hit)) > 12.0:
                continue
            return q_hit, qd_hit, self.time + lead
        return None

    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        o = obs["observation"]
        q = o[:3] * E.joint_safety_factor * LIMITS
        qd = o[3:6] * E.max_angular_velocity
        if self._q_previous is not None:  # the observation clips at 8 rad/s: use finite differences there
            qd = np.where(np.abs(o[3:6]) > 0.99, (q - self._q_previous) / E.dt, qd)
        self._q_previous = q
        target = E.goal_min + (E.goal_max - E.goal_min) * float(obs["desired_goal"][0]) + self.aim_beyond
        approaching = o[11] > 0.5 and o[13] < 0.5 and o[8] < 0.0
        if approaching and (self.plan is None or self.plan[2] - self.time > 0.05):
            self.plan = self._make_plan(o, target, q) or self.plan
        reference, velocity, acceleration = self.ready, np.zeros(3), np.zeros(3)
        if self.plan is not None:
            q_hit, qd_hit, t_hit = self.plan
            start = q_hit - 0.5 * qd_hit * self.accelerate
            s = self.time - t_hit
            if s < -self.accelerate:
                reference = start
            elif s < 0.0:
                acceleration = qd_hit / self.accelerate
                ramp = s + self.accelerate
                reference, velocity = start + 0.5 * acceleration * ramp**2, acceleration * ramp
            else:
                reference = q_hit + qd_hit * min(s, self.follow_through)
                velocity = qd_hit if s < self.follow_through else np.zeros(3)
        reference = np.clip(reference, -0.95 * LIMITS, 0.95 * LIMITS)
        self.time += E.dt
        mass_matrix, damping, gravity = _arm_dynamics(q)
        wanted = acceleration + self.kp * (reference - q) + self.kd * (velocity - qd)
        torque = mass_matrix @ wanted + damping @ qd + gravity
        return np.clip(torque / np.asarray(E.max_torques), -1.0, 1.0).astype(np.float32)


def _play(seed: int) -> tuple[float | None, bool]:
    """One episode with the scripted swing: x of the second bounce (None if none) and success."""
    env = gym.make("Tennis2D-v1")
    obs, _ = env.reset(seed=seed)
    controller = ScriptedSwing()
    for _ in range(500):
        obs, _, terminated, truncated, info = env.step(controller(obs))
        if obs["observation"][12] > 0.5:
            return float(obs["observation"][6] * E.position_scale), bool(info["is_success"])
        if terminated or truncated:
            break
    return None, False


# ---------------------------------------------------------------------------------------------------- tests
def test_check_env() -> None:
    env = gym.make("Tennis2D-v1")
    gym_check_env(env.unwrapped)
    # SB3's checker calls compute_reward on the env it gets, which gymnasium 1.x wrappers do not forward.
    sb3_check_env(env.unwrapped)


def test_spaces_and_initial_observation() -> None:
    env = Tennis2DEnv()
    obs, info = env.reset(seed=0)
    assert env.action_space.shape == (3,)
    assert obs["observation"].shape == (14,) and obs["observation"].dtype == np.float32
    assert obs["achieved_goal"].shape == obs["desired_goal"].shape == (4,)
    o = obs["observation"]
    np.testing.assert_allclose(o[:3], np.array(E.initial_joint_angles) / (1.3 * LIMITS), atol=1e-6)
    np.testing.assert_allclose(o[3:6], 0.0)
    assert o[6] == pytest.approx(1.0)  # the gun is at x = 6
    assert 0.2 / 6 <= o[7]
    np.testing.assert_array_equal(o[11:], 0.0)
    assert 0.0 <= obs["desired_goal"][0] <= 1.0 and np.all(obs["desired_goal"][1:] == 1.0)
    assert obs["achieved_goal"][0] == pytest.approx(1.0)  # (6 - 3) / 3
    assert info["is_success"] is False


def test_ball_gun_distribution() -> None:
    env = Tennis2DEnv()
    samples = []
    for seed in range(300):
        o = env.reset(seed=seed)[0]["observation"]
        vx, vy = o[8] * 5.4, o[9] * 5.4
        samples.append((o[7] * 6, math.hypot(vx, vy), math.atan2(vy, -vx), o[10] * 5, vx))
    height, speed, angle, spin, vx = np.array(samples).T
    assert np.all(vx < 0.0)
    assert abs(height.mean() - 1.2) < 0.03 and abs(height.std() - 0.1) < 0.02
    assert abs(speed.mean() - 5.4) < 0.05 and abs(speed.std() - 0.2) < 0.04
    assert np.all(np.abs(angle) <= 0.1 * math.pi + 1e-6) and angle.std() > 0.15
    assert abs(spin.std() - 5.0) < 0.6


def test_ball_flight_before_bounce() -> None:
    """Free flight: gravity -8 and a small quadratic drag."""
    env = Tennis2DEnv()
    o0 = env.reset(seed=4)[0]["observation"].astype(np.float64)
    x0, y0, vx0, vy0 = o0[6] * 6, o0[7] * 6, o0[8] * 5.4, o0[9] * 5.4
    for _ in range(20):
        o = env.step(np.zeros(3))[0]["observation"].astype(np.float64)
    t = 0.2
    assert o[11] == 0.0
    assert o[9] * 5.4 == pytest.approx(vy0 - 8.0 * t, abs=0.02)
    assert o[7] * 6 == pytest.approx(y0 + vy0 * t - 4.0 * t * t, abs=0.02)
    assert o[6] * 6 == pytest.approx(x0 + vx0 * t, abs=0.01)
    # Drag slows the ball a little: 5e-7 · v² / m ≈ 0.19 m/s² at 5.4 m/s.
    assert 0.0 < abs(vx0) - abs(o[8] * 5.4) < 0.1


def test_torque_directions_and_joint_limits() -> None:
    env = Tennis2DEnv()
    for joint in range(3):
        env.reset(seed=0)
        action = np.zeros(3, dtype=np.float32)
        action[joint] = 1.0
        before = env._current_joint_angles()[joint]
        env.step(action)
        env.step(action)
        # A positive torque turns the child link counter-clockwise relative to its parent.
        assert env._current_joint_angles()[joint] > before
        for _ in range(150):
            env.step(action)
        angles = env._current_joint_angles()
        assert abs(angles[joint]) < LIMITS[joint] + 0.05


def _rebound_ratio(env: Tennis2DEnv, position: tuple[float, float], speed: float) -> float:
    """Drop the ball straight down at ``speed`` and return |vy after| / |vy before| of its first bounce."""
    ball = env._ball
    ball.position, ball.velocity, ball.angular_velocity = position, (0.0, -speed), 0.0
    previous = -speed
    for _ in range(50):
        vy = float(env.step(np.zeros(3, dtype=np.float32))[0]["observation"][9]) * E.velocity_scale
        if vy > 0.0:
            return -vy / previous
        previous = vy
    raise AssertionError("the ball did not bounce")


def test_restitution_and_no_tunnelling() -> None:
    """Box2D's restitution rule (max of the pair): 0.9 on the ground and on the racket, even for fast balls."""
    env = Tennis2DEnv()
    env.reset(seed=0)
    assert _rebound_ratio(env, (4.0, 0.3), 4.0) == pytest.approx(0.9, abs=0.03)
    for speed in (5.0, 15.0, 25.0):
        env.reset(seed=0)
        env._place_robot(np.zeros(3))  # arm straight up, racket level at y ≈ 1.03
        assert _rebound_ratio(env, (1.05, 1.3), speed) == pytest.approx(0.9, abs=0.03)
        assert env._racket_hits == 1


def test_bounce_flags_and_ball_leaving_the_field() -> None:
    """Without a hit the ball bounces twice in front of the robot or flies past; the flags follow the bounces."""
    env = gym.make("Tennis2D-v1")
    obs, _ = env.reset(seed=3)  # a high ball that passes over the resting arm
    second_bounce_steps = []
    previous_bounces = 0
    ball_out_seen = False
    for step in range(500):
        obs, reward, terminated, truncated, info = env.step(np.zeros(3, dtype=np.float32))
        o, achieved = obs["observation"], obs["achieved_goal"]
        np.testing.assert_array_equal(achieved[1:], o[11:])
        assert achieved[0] == pytest.approx((o[6] * 6 - 3) / 3, abs=1e-5)
        assert o[11] == float(info["n_bounces"] >= 1) and o[13] == float(info["n_bounces"] >= 2)
        if o[12]:
            second_bounce_steps.append(step)
            assert previous_bounces < 2 <= info["n_bounces"]
        # The env asks hierarchies to end their current subgoal exactly at the second bounce.
        assert info["interrupt_subgoal"] == bool(o[12])
        previous_bounces = info["n_bounces"]
        assert not terminated and reward == -1.0  # failures do not end the episode
        if info["ball_out"]:
            if not ball_out_seen:
                frozen = o.copy()
                ball_out_seen = True
            np.testing.assert_array_equal(o[6:], frozen[6:])
            np.testing.assert_array_equal(o[8:11], 0.0)
        if truncated:
            break
    assert truncated and step == 499
    assert len(second_bounce_steps) == 1
    assert ball_out_seen and frozen[6] * 6 < E.field_x[0]


def test_compute_reward_batch() -> None:
    env = Tennis2DEnv()
    desired = np.array([[0.5, 1, 1, 1]] * 6, dtype=np.float32)
    achieved = np.array(
        [
            [0.5, 1, 1, 1],  # second bounce on the target
            [0.5 + 0.39 / 3, 1, 1, 1],  # 0.39 m off: inside
            [0.5 - 0.41 / 3, 1, 1, 1],  # 0.41 m off: outside
            [0.5, 1, 0, 1],  # the ball lies on the target after the second bounce
            [0.5, 1, 0, 0],  # first bounce on the target
            [0.5, 0, 0, 0],  # flying over the target
        ],
        dtype=np.float32,
    )
    rewards = env.compute_reward(achieved, desired, [{}] * 6)
    np.testing.assert_array_equal(rewards, [0.0, 0.0, -1.0, -1.0, -1.0, -1.0])
    assert rewards.shape == (6,)
    assert env.compute_reward(achieved[0], desired[0], {}) == 0.0
    assert env.compute_reward(achieved[2], desired[2], {}) == -1.0
    # Hindsight goals with other flags are compared flag by flag.
    assert env.compute_reward(achieved[5], achieved[5], {}) == 0.0


def test_same_seed_same_trajectory() -> None:
    def rollout(env: gym.Env, seed: int) -> np.ndarray:
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        trace = [obs["observation"]]
        for _ in range(200):
            obs, *_ = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
            trace.append(np.concatenate([obs["observation"], obs["achieved_goal"], obs["desired_goal"]]))
        return np.concatenate(trace)

    env_a, env_b = gym.make("Tennis2D-v1"), gym.make("Tennis2D-v1")
    rollout(env_b, 11)  # a different history must not matter
    np.testing.assert_array_equal(rollout(env_a, 5), rollout(env_b, 5))
    assert not np.array_equal(rollout(env_a, 5), rollout(env_a, 6))


def test_subgoal_spec() -> None:
    env = gym.make("Tennis2D-v1")
    spec = env.unwrapped.subgoal_spec
    obs, _ = env.reset(seed=0)
    spec.check_observation_space(env.observation_space)
    achieved = spec.achieved_subgoal(obs["observation"])
    assert achieved.shape == spec.space.shape == (6,)
    np.testing.assert_array_equal(achieved, obs["observation"][:6])
    np.testing.assert_array_equal(spec.space.low, -1.0)
    np.testing.assert_array_equal(spec.space.high, 1.0)
    assert spec.groups == [[i] for i in range(6)]
    np.testing.assert_array_equal(spec.thresholds, [0.2] * 6)
    assert spec.low_observation(obs["observation"]).shape == (6,)
    batch = np.stack([obs["observation"]] * 4)
    assert spec.achieved_subgoal(batch).shape == (4, 6)
    assert spec.is_achieved(achieved, achieved + 0.19).all() and not spec.is_achieved(achieved, achieved + 0.21).any()


def test_scripted_swing_returns_the_ball() -> None:
    """
    The scripted swing returns the ball to the far side (second bounce at x > 3 m) in 12 of these 20 episodes and
    lands it in the target zone in 5 (73 % and 28 % over seeds 0-99; of the other 27, 12 balls pass out of the
    racket's reach and 15 returns fall short). The bounds leave room for platform-dependent rounding.
    """
    results = [_play(seed) for seed in range(20)]
    far = sum(landing is not None and landing > 3.0 for landing, _ in results)
    successes = sum(success for _, success in results)
    assert far >= 9, results
    assert successes >= 3, results


def test_success_terminates_with_reward_zero() -> None:
    env = gym.make("Tennis2D-v1")
    for seed in range(20):
        obs, _ = env.reset(seed=seed)
        controller = ScriptedSwing()
        for _ in range(500):
            obs, reward, terminated, truncated, info = env.step(controller(obs))
            if terminated or truncated:
                break
        if info["is_success"]:
            assert terminated and reward == 0.0
            assert obs["achieved_goal"][1:].tolist() == [1.0, 1.0, 1.0]
            assert abs(obs["achieved_goal"][0] - obs["desired_goal"][0]) * 3 <= 0.4 + 1e-6
            return
    pytest.fail("no success in 20 scripted episodes")


@pytest.mark.parametrize("timed", [True, False])
def test_render_rgb_array(timed: bool) -> None:
    env = gym.make("Tennis2D-v1", render_mode="rgb_array")
    env.reset(seed=0)
    env.unwrapped.show_subgoal(np.array([0.3, -0.4, -0.5, 0.5, 0.2, 0.0]), 12.0 if timed else None)
    env.step(env.action_space.sample())
    frame = env.render()
    assert frame.shape == (300, 900, 3) and frame.dtype == np.uint8
    # The ghost arm is drawn in blue.
    assert np.any((frame[..., 2] > 200) & (frame[..., 0] < 150))
    env.unwrapped.show_subgoal(None)
    assert env.render().shape == (300, 900, 3)
    env.close()
