"""
How many of the higher level's transitions on Tennis2D can take a hindsight goal, with and without the env's
interruption of the current subgoal at the ball's second bounce.

    python benchmarks/investigations/tennis_hindsight_share.py --episodes 100 --env Tennis2D-v1

The higher level's HER on Tennis2D may only use achieved goals at the ball's second bounce
(``hindsight_goal_filter``). Without the interruption, a higher-level transition ends at that step only by chance;
with it, the transition in progress ends exactly there. Both hierarchies act uniformly at random (no training), so
the figures describe the data a run starts from. Writes ``benchmarks/results/<env>/hindsight_share.md``.
"""

from __future__ import annotations

import argparse
import pathlib
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

RESULTS = pathlib.Path(__file__).resolve().parent.parent / "results"


class WithoutInterruption(gym.Wrapper):
    """Removes the env's ``interrupt_subgoal`` info key: the hierarchy's segments end only by time or the env."""

    interrupts_subgoals = False

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        info = {key: value for key, value in info.items() if key != "interrupt_subgoal"}
        return observation, reward, terminated, truncated, info


class StopAfterEpisodes(BaseCallback):
    """Ends ``learn`` once the hierarchy has finished ``episodes`` episodes."""

    def __init__(self, episodes: int) -> None:
        super().__init__()
        self.episodes = episodes
        self.second_bounces = 0  # episodes whose ball bounced at least twice, from the env's infos

    def _on_step(self) -> bool:
        for done, info in zip(self.locals["dones"], self.locals["infos"]):
            self.second_bounces += bool(done) and info.get("n_bounces", 0) >= 2
        return self.model._episode_num < self.episodes


def measure(env_id: str, episodes: int, interrupt: bool, seed: int) -> dict[str, float]:
    """
    Run ``episodes`` random-policy episodes of HiTS (the yml's budget) and count the higher level's transitions.

    :param env_id: Tennis2D-v1 or its Box2D twin
    :param episodes: episodes to run
    :param interrupt: keep the env's interruption at the second bounce
    :param seed: seed of the env and the hierarchy
    :return: the shares
    """
    import sb3_hits_envs  # noqa: F401
    from sb3_hits import HiTS

    env = gym.make(env_id)
    if not interrupt:
        env = WithoutInterruption(env)
    model = HiTS(
        "MultiInputPolicy",
        env,
        subgoal_budget=8,
        learner_kwargs=dict(buffer_size=episodes * 20, learning_starts=10**12, policy_kwargs=dict(net_arch=[8])),
        seed=seed,
    )
    counter = StopAfterEpisodes(episodes)
    model.learn(10**9, callback=counter, log_interval=0)
    second_bounces = counter.second_bounces
    bounces = 0
    buffer = model.high.replay_buffer
    stored = buffer.pos if not buffer.full else buffer.buffer_size
    hindsight = buffer.hindsight[:stored, 0]
    at_second_bounce = buffer.goal_source[:stored, 0] & hindsight
    eligible = (buffer.goal_candidates[:stored, 0] > 0) & hindsight
    episode_starts = np.unique(buffer.ep_start[:stored, 0][hindsight])
    for start in episode_starts:
        length = int(buffer.ep_length[start, 0])
        bounces += bool(buffer.goal_source[(start + np.arange(length)) % buffer.buffer_size, 0].any())
    return {
        "episodes": float(len(episode_starts)),
        "transitions": float(hindsight.sum()),
        "ending at the second bounce": float(at_second_bounce.mean()),
        "with an eligible (strictly later) hindsight goal": float(eligible.mean()),
        "episodes with a transition at the second bounce": bounces / max(len(episode_starts), 1),
        "episodes with a second bounce": second_bounces / max(len(episode_starts), 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="Tennis2D-v1")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rows = {
        label: measure(args.env, args.episodes, interrupt, args.seed)
        for label, interrupt in (("without the interruption", False), ("with the interruption", True))
    }
    keys = list(next(iter(rows.values())))
    lines = [
        f"# {args.env}: the higher level's transitions that can take a hindsight goal",
        "",
        f"Random policies at both levels, {args.episodes} episodes, budget 8, seed {args.seed}:",
        f"`python benchmarks/investigations/tennis_hindsight_share.py --episodes {args.episodes} --env {args.env}`.",
        "",
        "| | " + " | ".join(keys) + " |",
        "|---|" + "---|" * len(keys),
    ]
    for label, values in rows.items():
        cells = [f"{values[key]:.0f}" if key in ("episodes", "transitions") else f"{values[key]:.3f}" for key in keys]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    text = "\n".join(lines) + "\n"
    folder = RESULTS / args.env
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "hindsight_share.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
