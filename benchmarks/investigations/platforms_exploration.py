"""
How far a trained HiTS lower level gets on Platforms-v1 when its timed subgoals explore.

HER teaches the higher level to reach the goal on the ledge only once some training episode has brought the ball
near it. This script measures how often that happens: the lower level of a trained run follows timed subgoals
from one of three sources, for ``--episodes`` episodes of 10 subgoals each:

* ``policy``: the run's own higher level, sampling its actions (SAC's stochastic policy, without the
  training's share of uniform random actions);
* ``policy-deterministic-lower``: the same, with the lower level taking its mean actions (as while a subgoal is
  tested with ``deterministic_testing=True``; the first step of each segment comes from the sampling call that
  draws the subgoal);
* ``uniform``: subgoals uniform in the subgoal space, Δt uniform in [Δt_min, Δt_max] (the training's random
  timed subgoals; a higher level that only explores).

Except in ``policy-deterministic-lower``, the lower level samples its actions (no uniform random actions).

For each source it prints the share of episodes that reach each stage of the solution (the trigger fired, the
ball high on the elevator, on platform1, high on platform1, on the ledge, at the goal) and the share of timed
subgoals the lower level missed when their time ran out, and writes
``benchmarks/results/Platforms-v1/exploration_<run>.md``:

    python benchmarks/investigations/platforms_exploration.py --run hits_seed0 --episodes 200

With ``--trace`` it also lists the timed subgoals of one episode of the evaluation's policy (both levels
deterministic): what the higher level asks for, and where the ball is when each is due.

With ``--replay`` it also counts, in the run's lower-level replay buffer (``benchmarks/checkpoints/``, not in git),
the share of stored transitions whose ball position lies in each stage's region.

Its envs are made with the keyword arguments the run was trained with (``--env-kwarg``, in the run's JSON).

The file also gives the env's boarding window, no learner involved: the ball waits k = 0 … 129 steps at the
start, then rolls right at full force until it is over the pit (and is then held near the elevator's middle);
the launches after which it rides the elevator up (rather than rolling into the pit beneath it or bouncing off
its side), their waiting times and their arrival steps at the pit modulo the elevator's period (≈ 125.7 steps,
lowest at ≈ 18.8).
"""

from __future__ import annotations

import argparse
import pathlib
import sys
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from sb3_hits_envs.platforms.platforms import DT

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))  # benchmarks/, for reproduce

import reproduce

if TYPE_CHECKING:
    import gymnasium as gym

    from sb3_hits import HiTS

RESULTS = reproduce.RESULTS / "Platforms-v1"

# Stages of the solution, each a test on the ball's position (x, y) and whether the trigger has fired.
STAGES: dict[str, Any] = {
    "trigger fired": None,  # read off the env
    "high on the elevator (x > 0.5, y > -0.3)": lambda x, y: (x > 0.5) & (y > -0.3),
    "on platform1 (0 < x < 0.5, y > -0.1)": lambda x, y: (x > 0.0) & (x < 0.5) & (y > -0.1),
    "high on platform1 (0 < x < 0.5, y > 0.2)": lambda x, y: (x > 0.0) & (x < 0.5) & (y > 0.2),
    "on the ledge (x < 0, y > 0.4)": lambda x, y: (x < 0.0) & (y > 0.4),
    "goal reached": None,  # the env's success
}


def uniform_subgoal(model: HiTS, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """A timed subgoal uniform in the subgoal box, Δt uniform in [Δt_min, Δt_max] (as training's random ones)."""
    assert model.subgoal_spec is not None and model.delta_t_max is not None
    space = model.subgoal_spec.space
    subgoal = rng.uniform(space.low, space.high).astype(np.float32)
    return subgoal, float(rng.uniform(model.delta_t_min, model.delta_t_max))


SOURCES = ("policy", "policy-deterministic-lower", "uniform")


def run_episode(
    model: HiTS, env: gym.Env, source: str, seed: int, rng: np.random.Generator
) -> tuple[dict[str, bool], int, int]:
    """
    One episode of 10 timed subgoals; the stages it reached and how many of its timed subgoals were missed.

    :param model: a trained HiTS model of Platforms-v1
    :param env: a Platforms-v1 env (reset here; its reset rebuilds the physics, so episodes are independent)
    :param source: one of :data:`SOURCES`
    :param seed: env seed
    :param rng: draws the uniform subgoals
    :return: the stages reached, timed subgoals missed and timed subgoals whose time ran out
    """
    platforms = env.unwrapped
    observation, _ = env.reset(seed=seed)
    reached = dict.fromkeys(STAGES, False)
    budget = model.subgoal_budget or 10
    assert model.subgoal_spec is not None
    spec = model.subgoal_spec
    state: tuple[np.ndarray, ...] | None = None
    subgoals = missed = timed_out = 0
    while True:
        new_subgoal = state is None or float(state[1][0]) <= 0.0  # the last timed subgoal's time is up
        if new_subgoal:
            if subgoals == budget:
                return reached, missed, timed_out
            subgoals += 1
            if source == "uniform":
                subgoal, delta_t = uniform_subgoal(model, rng)
                state = (subgoal[None], np.array([delta_t]), np.array([subgoals]))
        # With time left in `state`, predict keeps the given subgoal; without, the higher level picks one.
        deterministic = source == "policy-deterministic-lower" and not new_subgoal
        action, state = model.predict(observation, state, deterministic=deterministic)
        observation, _, terminated, truncated, _ = env.step(action)
        if float(state[1][0]) <= 0.0 and not (terminated or truncated):
            achieved = spec.achieved_subgoal(observation["observation"][None])
            missed += int(not spec.is_achieved(achieved, state[0])[0])
            timed_out += 1
        x, y = (float(value) for value in observation["observation"][:2])
        for name, test in STAGES.items():
            if test is not None and test(x, y):
                reached[name] = True
        if platforms._trigger_step is not None:
            reached["trigger fired"] = True
        if terminated:
            reached["goal reached"] = True
        if terminated or truncated:
            return reached, missed, timed_out


@dataclass
class TracedSubgoal:
    """One timed subgoal of a traced episode."""

    emitted_step: int  # env steps before the higher level emitted it
    subgoal: np.ndarray  # (x, y, vx, vy)
    delta_t: float
    due_step: int | None = None  # None: the episode ended before it was due
    achieved_subgoal: np.ndarray | None = None  # the ball's (x, y, vx, vy) when it was due
    achieved: bool = False


def trace_episode(model: HiTS, env: gym.Env, seed: int) -> list[TracedSubgoal]:
    """
    The timed subgoals of one episode of the evaluation's policy (both levels deterministic).

    :param model: a trained HiTS model of Platforms-v1
    :param env: a Platforms-v1 env (reset here)
    :param seed: env seed
    :return: the budgeted timed subgoals in the order emitted
    """
    from sb3_hits.evaluation import beyond_budget

    assert model.subgoal_spec is not None
    spec = model.subgoal_spec
    observation, _ = env.reset(seed=seed)
    state: tuple[np.ndarray, ...] | None = None
    traced: list[TracedSubgoal] = []
    step = 0
    while True:
        action, new_state = model.predict(observation, state=state, deterministic=True)
        assert new_state is not None
        if beyond_budget(model, new_state):
            return traced
        if state is None or float(state[1][0]) <= 0.0:
            # predict has already counted this step against the new subgoal's time.
            traced.append(TracedSubgoal(step, new_state[0][0].copy(), float(new_state[1][0]) + 1.0))
        state = new_state
        observation, _, terminated, truncated, _ = env.step(action)
        step += 1
        if float(state[1][0]) <= 0.0:
            achieved_subgoal = spec.achieved_subgoal(observation["observation"][None])
            traced[-1].due_step, traced[-1].achieved_subgoal = step, achieved_subgoal[0]
            traced[-1].achieved = bool(spec.is_achieved(achieved_subgoal, state[0])[0])
        if terminated or truncated:
            return traced


def trace_lines(traced: list[TracedSubgoal], seed: int) -> list[str]:
    """The markdown table of :func:`trace_episode`'s subgoals."""

    def vector(values: np.ndarray | None) -> str:
        return "–" if values is None else "(" + ", ".join(f"{value:.2f}" for value in values) + ")"

    lines = [
        f"One episode of the evaluation's policy (env seed {seed}, both levels deterministic): each timed subgoal "
        "(x, y, vx, vy) and the ball's when it was due",
        "",
        "| emitted at step | subgoal | Δt | due at step | ball when due | achieved |",
        "|---|---|---|---|---|---|",
    ]
    for entry in traced:
        due = "–" if entry.due_step is None else str(entry.due_step)
        lines.append(
            f"| {entry.emitted_step} | {vector(entry.subgoal)} | {entry.delta_t:.1f} | {due} | "
            f"{vector(entry.achieved_subgoal)} | {'yes' if entry.achieved else 'no'} |"
        )
    return lines


ELEVATOR_PERIOD = 2 * np.pi / 3 / DT  # steps: the elevator moves at ω = 3 rad/s


def boarding_window(waits: int = 130) -> list[tuple[int, int]]:
    """
    The full-force launches from the start that board the elevator.

    :param waits: launches after waiting 0 … ``waits - 1`` steps at rest
    :return: per launch that rode the elevator up to y > -0.3: its waiting time and its arrival step at the pit
        modulo the elevator's period
    """
    import gymnasium as gym

    env = gym.make("Platforms-v1")
    boarded = []
    for wait in range(waits):
        observation, _ = env.reset(seed=0)
        for _ in range(wait):
            observation, *_ = env.step(np.zeros(1, dtype=np.float32))
        step, arrival, highest, lowest = wait, None, -np.inf, np.inf
        while step < 499 and (arrival is None or step - arrival <= 110):
            x = float(observation["observation"][0])
            # Full force until over the pit, then hold the ball near the elevator's middle.
            force = 1.0 if x < 0.62 else (-0.3 if x > 0.8 else 0.0)
            observation, _, terminated, truncated, _ = env.step(np.array([force], dtype=np.float32))
            step += 1
            x, y = (float(value) for value in observation["observation"][:2])
            if arrival is None and x > 0.5:
                arrival = step
            if arrival is not None:
                highest, lowest = max(highest, y), min(lowest, y)
            if terminated or truncated:
                break
        if arrival is not None and highest > -0.3 and lowest > -0.9:
            boarded.append((wait, round(arrival % ELEVATOR_PERIOD)))
    return boarded


def replay_shares(run: str) -> tuple[int, dict[str, float]]:
    """
    Shares of the lower level's stored transitions with the ball in each stage's region (and in the pit).

    :param run: a HiTS run on Platforms-v1 whose buffers are under ``benchmarks/checkpoints/Platforms-v1/``
    :return: the number of stored transitions and the shares
    """
    from stable_baselines3.common.save_util import load_from_pkl

    path = reproduce.buffer_path(RESULTS / "checkpoints" / run)
    if not path.exists():
        sys.exit(f"No replay buffers at {path} (they are not in git): run without --replay.")
    lower = load_from_pkl(path)["level_0"]
    stored = lower.buffer_size if lower.full else lower.pos
    position = lower.observations["observation"][:stored, 0, :2]
    x, y = position[:, 0], position[:, 1]
    shares = {name: float(np.mean(test(x, y))) for name, test in STAGES.items() if test is not None}
    shares["in the pit beneath the elevator (x > 0.5, y < -0.9)"] = float(np.mean((x > 0.5) & (y < -0.9)))
    return stored, shares


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[1], formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument("--run", required=True, help="a HiTS run on Platforms-v1, e.g. hits_seed0")
    parser.add_argument("--episodes", type=int, default=200, help="episodes per source")
    parser.add_argument("--sources", nargs="+", default=list(SOURCES), choices=SOURCES)
    parser.add_argument("--seed", type=int, default=0, help="seeds the env resets and the uniform subgoals")
    parser.add_argument("--replay", action="store_true", help="also count the run's stored lower-level transitions")
    parser.add_argument("--trace", action="store_true", help="also list one deterministic episode's subgoals")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        sys.exit(f"--episodes must be at least 1, got {args.episodes}.")

    import gymnasium as gym
    import torch as th

    import sb3_hits_envs  # noqa: F401
    from sb3_hits import HiTS

    th.set_num_threads(1)
    th.manual_seed(args.seed)
    model_path = reproduce.checkpoint_files(RESULTS / "checkpoints" / args.run) / "model.zip"
    if not model_path.exists():
        sys.exit(
            f"No checkpoint at {model_path}: name a HiTS run of benchmarks/results/Platforms-v1 (e.g. hits_seed0)."
        )
    # The run's own env: some variants change its constructor's arguments (``--env-kwarg``).
    env_kwargs = reproduce.recorded_env_kwargs("Platforms-v1", args.run)
    model = HiTS.load(model_path, env=gym.make("Platforms-v1", **env_kwargs))
    shares: dict[str, dict[str, float]] = {}
    for source in args.sources:
        # Each source draws from its own seeded generators, whichever sources run before it.
        rng = np.random.default_rng(args.seed)
        th.manual_seed(args.seed)
        counts = dict.fromkeys(STAGES, 0)
        missed = timed_out = 0
        env = gym.make("Platforms-v1", **env_kwargs)
        for episode in range(args.episodes):
            seed = args.seed * 100_000 + episode
            reached, episode_missed, episode_timed_out = run_episode(model, env, source, seed, rng)
            for name, hit in reached.items():
                counts[name] += int(hit)
            missed, timed_out = missed + episode_missed, timed_out + episode_timed_out
        shares[source] = {name: count / args.episodes for name, count in counts.items()}
        shares[source]["timed subgoals missed (share of those whose time ran out)"] = missed / max(timed_out, 1)
        print(f"{source}: " + ", ".join(f"{name} {share:.3f}" for name, share in shares[source].items()), flush=True)
    arguments = argv if argv is not None else sys.argv[1:]
    command = "python benchmarks/investigations/platforms_exploration.py " + " ".join(arguments)
    lines = [
        f"# Platforms-v1: how far the lower level of `{args.run}` gets while exploring",
        "",
        f"Produced by `{command.strip()}` (see the script's docstring). At {model.num_timesteps:,} training steps; "
        f"{args.episodes} episodes per source; share of episodes that reached each stage at least once.",
        "",
        "| stage | " + " | ".join(shares) + " |",
        "|---|" + "---|" * len(shares),
    ]
    rows = list(next(iter(shares.values())))
    lines += [f"| {name} | " + " | ".join(f"{shares[s][name]:.3f}" for s in shares) + " |" for name in rows]
    if args.replay:
        stored, replay = replay_shares(args.run)
        heading = f"The run's lower-level replay buffer ({stored:,} transitions, the latest): share with the ball"
        lines += ["", heading, ""]
        lines += ["| region | share |", "|---|---|"] + [f"| {name} | {share:.5f} |" for name, share in replay.items()]
    if args.trace:
        trace_seed = args.seed * 100_000
        traced = trace_episode(model, gym.make("Platforms-v1", **env_kwargs), trace_seed)
        lines += ["", *trace_lines(traced, trace_seed)]
    boarded = boarding_window()
    waits, phases = [wait for wait, _ in boarded], sorted(phase for _, phase in boarded)
    window = (
        f"after waiting {min(waits)} to {max(waits)} steps; they reach the pit at arrival phases "
        f"{', '.join(map(str, phases))} (steps modulo the elevator's period of {ELEVATOR_PERIOD:.1f}, lowest at ≈ 18.8)"
        if boarded
        else "none"
    )
    lines += [
        "",
        f"Boarding window (no learner): {len(boarded)} of 130 launches from the start (one per waiting time 0 … 129 "
        f"steps, full force until over the pit) ride the elevator up: {window}.",
    ]
    output = RESULTS / f"exploration_{args.run}.md"
    output.write_text("\n".join(lines) + "\n")
    print(f"wrote {output}")


if __name__ == "__main__":
    main()
