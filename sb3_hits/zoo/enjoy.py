"""Run a saved model: episodes end at the subgoal budget; rendered frames show the lower level's current subgoal."""

from __future__ import annotations

import json
import pathlib
import zipfile
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_hits.common import HierarchicalAlgorithm
from sb3_hits.zoo.hyperparams import PROJECT_ALGOS, ZooError


@dataclass
class Episode:
    """What one episode gave."""

    episode_return: float
    length: int
    success: bool
    subgoals: int


def saved_algo(path: pathlib.Path) -> str | None:
    """
    Which of ``hits``, ``hac`` and ``sac`` a saved zip holds, from the parameters in its ``data`` (``None`` if
    unreadable).

    :param path: the model's zip file
    """
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None
    if "delta_t_max" in data and "n_levels" in data:
        return "hits"
    if "max_actions" in data and "n_levels" in data:
        return "hac"
    if "ent_coef" in data or "replay_buffer_class" in data:
        return "sac"
    return None


def load_model(algo: str, path: str | pathlib.Path, env: gym.Env, device: str = "auto") -> BaseAlgorithm:
    """
    Load a saved model with ``env`` attached (HAC's ``predict`` and SAC+HER's buffer need the env's reward).

    :param algo: ``hits``, ``hac`` or ``sac``
    :param path: the model's zip file
    :param env: the env it will run in
    :param device: PyTorch device
    :return: the model
    """
    path = pathlib.Path(path)
    if not path.is_file():
        raise ZooError(f"No saved model at {path}.")
    saved = saved_algo(path)
    if saved is not None and saved != algo and not (algo == "hac_time" and saved == "hac"):
        raise ZooError(f"{path} holds a {saved} model, not {algo}: use --algo {saved}.")
    # DummyVecEnv calls the lambda at once: the VecEnv wraps this very env object.
    return PROJECT_ALGOS[algo].load(path, env=DummyVecEnv([lambda: env]), device=device)


def run_episodes(
    model: BaseAlgorithm,
    env: gym.Env,
    n_episodes: int,
    deterministic: bool = True,
    seed: int | None = None,
    frames: list[np.ndarray] | None = None,
) -> list[Episode]:
    """
    Run episodes as the hierarchy is trained and evaluated: an episode ends when the env ends it or the subgoal
    budget is used up. Envs that draw subgoals are told each new one (``env.unwrapped.show_subgoal``).

    :param model: the model
    :param env: a single env; rendered after every step if it has a render mode
    :param n_episodes: number of episodes
    :param deterministic: mean actions at every level
    :param seed: seed of the first reset (then ``seed + i``)
    :param frames: if given, rendered ``rgb_array`` frames are appended to it
    :return: the episodes
    """
    shows_subgoals = callable(getattr(env.unwrapped, "show_subgoal", None))
    subgoal_dim = getattr(getattr(env.unwrapped, "subgoal_spec", None), "subgoal_dim", None)
    hierarchy = model if isinstance(model, HierarchicalAlgorithm) else None
    episodes = []
    for index in range(n_episodes):
        observation, _ = env.reset(seed=None if seed is None else seed + index)
        state: Any = None
        episode_return, length, success, subgoals = 0.0, 0, False, 0
        if frames is not None:
            frames.append(env.render())  # type: ignore[arg-type]
        while True:
            previous = state
            action, state = model.predict(observation, state=state, deterministic=deterministic)
            if hierarchy is not None and hierarchy.budget_exhausted(state)[0]:
                break  # training would have ended the episode before this step
            shown = hierarchy.started_subgoal(state, previous) if hierarchy is not None else None
            if shown is not None:
                subgoals += 1
                if shows_subgoals:
                    # HAC+time's subgoal carries a desired time after the env's subgoal dimensions.
                    env.unwrapped.show_subgoal(shown[0][:subgoal_dim], shown[1])  # type: ignore[attr-defined]
            observation, reward, terminated, truncated, info = env.step(action)
            episode_return += float(reward)
            length += 1
            success |= bool(info.get("is_success", reward == 0))
            if frames is not None:
                frames.append(env.render())  # type: ignore[arg-type]
            elif env.render_mode == "human":
                env.render()
            if terminated or truncated:
                break
        episodes.append(Episode(episode_return, length, success, subgoals))
    return episodes


def save_video(frames: list[np.ndarray], path: str | pathlib.Path, fps: int) -> pathlib.Path:
    """
    Write frames as an animated GIF (Pillow) or an MP4 (imageio with its ffmpeg plugin).

    :param frames: RGB frames
    :param path: ``.gif`` or ``.mp4`` file
    :param fps: frames per second
    :return: the path
    """
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".gif":
        from PIL import Image

        images = [Image.fromarray(np.asarray(frame, dtype=np.uint8)) for frame in frames]
        images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    elif path.suffix == ".mp4":
        try:
            import imageio.v2 as imageio
        except ImportError as error:
            raise ZooError("Writing .mp4 needs imageio and imageio-ffmpeg; write a .gif instead.") from error
        imageio.mimsave(path, [np.asarray(frame, dtype=np.uint8) for frame in frames], fps=fps)
    else:
        raise ZooError(f"Unknown video format {path.suffix!r}: use .gif or .mp4.")
    return path
