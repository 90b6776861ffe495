"""
Render one frame per environment, with a subgoal drawn, to ``docs/frames/<EnvId>.png``.

Usage::

    python benchmarks/render_frames.py                   # every env in FRAMES
    python benchmarks/render_frames.py --envs Platforms-v1

Each entry of ``FRAMES`` maps an env id to a function that takes the unwrapped env (made with
``render_mode="rgb_array"`` and reset), brings it into a telling state, calls ``show_subgoal`` and returns the
frame. Add an env by adding an entry.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from PIL import Image

import sb3_hits_envs  # noqa: F401  (registers the env ids)

FRAME_DIR = Path(__file__).resolve().parent.parent / "docs" / "frames"


def platforms_frame(env: Any) -> np.ndarray:
    """The ball waits on the raised elevator; the timed subgoal asks it to be on the lowered platform1 soon."""
    from sb3_hits_envs.platforms.platforms import platform0_y

    env._step_count = 200
    env._trigger_step = 110  # fired 90 steps ago: platform1 is near its lowest point
    env._prepare_platforms()
    env._ball.position = (0.62, platform0_y(200) + 0.1)
    env._ball.velocity = (0.0, 0.0)
    env._prepare_platforms()
    subgoal = np.array([0.3, -0.05, -0.6, 0.0], dtype=np.float32)
    if env.subgoal_spec.subgoal_dim == 5:  # PlatformsTime: the subgoal holds the desired time
        env.show_subgoal(np.append(subgoal, np.float32(2 * 215 / 500 - 1)))
    else:
        env.show_subgoal(subgoal, 15.0)
    return env.render()


def drawbridge_frame(env: Any) -> np.ndarray:
    """The ship has waited with furled sails and accelerates towards the opening bridge."""
    for step in range(540):
        env.step(np.array([1.0 if step >= 254 else -1.0], dtype=np.float32))
    # Be at the bridge (pos 4.4), at full speed with full sails, in 30 steps.
    env.show_subgoal(np.array([2 * 4.4 / 10 - 1, 1.0, 1.0], dtype=np.float32), 30.0)
    return env.render()


def pendulum_frame(env: Any) -> np.ndarray:
    """The pendulum swings up; the subgoal asks for it near upright, still turning, in 12 steps."""
    env._set_state(np.array([2.3]), np.array([-4.0]))
    env.show_subgoal(np.array([0.6, -3.0], dtype=np.float32), 12.0)
    return env.render()


def ur5_frame(env: Any) -> np.ndarray:
    """The arm turns towards its goal (green ghost) through a subgoal pose (orange ghost, wrist velocity)."""
    env._set_state(np.array([-0.3, -0.1, -0.2]), np.zeros(3))
    env.goal = np.array([1.6, -0.6, 0.5])
    env.show_subgoal(np.array([0.7, -0.35, 0.2, 1.5, -0.5, 0.5], dtype=np.float32), 10.0)
    return env.render()


def tennis2d_frame(env: Any) -> np.ndarray:
    """The ball has bounced once and approaches; the timed subgoal is the racket pose and swing of the hit."""
    for _ in range(55):
        env.step(np.zeros(3, dtype=np.float32))
    env._place_robot(np.array([0.5, -1.3, -0.2]))  # a backswing, at rest
    hit_angles = np.array([-0.05, -0.75, -0.5])
    hit_velocities = np.array([-2.0, 3.0, -0.5])
    scale = env.joint_safety_factor * np.array([env.rod_limit, env.rod_limit, env.racket_limit])
    env.show_subgoal(np.concatenate([hit_angles / scale, hit_velocities / env.max_angular_velocity]), 28.0)
    return env.render()


def ant_four_rooms_frame(env: Any) -> np.ndarray:
    """The ant walks from its room towards the doorway; the goal (green) lies two rooms away."""
    env.reset(seed=0, options={"goal": [4.5, -4.0, 0.5], "start": [-4.0, 4.0]})
    for _ in range(5):
        env.step(np.zeros(8, dtype=np.float32))
    env.show_subgoal(np.array([-1.0, 5.0, 0.5, 1.5, 0.3], dtype=np.float32), 20.0)
    return env.render()


def ball_in_cup_frame(env: Any) -> np.ndarray:
    """The ball hangs beside the cup; the subgoal (blue ghost cup) asks the cup to move left."""
    env.reset(seed=1)
    for _ in range(30):
        env.step(np.zeros(2, dtype=np.float32))
    env.show_subgoal(np.array([-0.12, 0.0, -1.0, 1.0], dtype=np.float32), 8.0)
    return env.render()


FRAMES: dict[str, Callable[[Any], np.ndarray]] = {
    "Platforms-v1": platforms_frame,
    "PlatformsTime-v1": platforms_frame,
    "Drawbridge-v1": drawbridge_frame,
    "UR5Reacher-v1": ur5_frame,
    "PendulumHAC-v1": pendulum_frame,
    "AntFourRooms-v1": ant_four_rooms_frame,
    "BallInCup-v1": ball_in_cup_frame,
    "Tennis2D-v1": tennis2d_frame,
}


def render_frame(env_id: str, out_dir: Path = FRAME_DIR) -> Path:
    """
    Render the frame of one env and save it.

    :param env_id: a key of ``FRAMES``
    :param out_dir: folder of the PNG files
    :return: the path of the written file
    """
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    frame = FRAMES[env_id](env.unwrapped)
    env.close()
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{env_id}.png"
    Image.fromarray(frame).save(path)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="*", default=list(FRAMES), help="env ids (default: all in FRAMES)")
    args = parser.parse_args()
    for env_id in args.envs:
        print(render_frame(env_id))


if __name__ == "__main__":
    main()
