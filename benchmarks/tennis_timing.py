"""
When do subgoals end relative to the racket's contact with the ball? (The paper's Fig. S3, Tennis2D.)

    python benchmarks/tennis_timing.py --runs hits_seed0 hac_seed0 --episodes 100

Loads the named reproduction runs' models (``benchmarks/results/Tennis2D-v1/checkpoints/<run>/``), runs
deterministic episodes (ending at the subgoal budget, as in training) and records, for every episode in which the
racket touches the ball, ``t_a - t_c``: the time each subgoal is due (HiTS: the step at which its timed subgoal
is to be achieved, ``t + Δt``; HAC: the step at which the lower level hands control back) minus the step of the
first contact. A higher level that has learned when the task is decided puts its subgoals around ``t_c``; the
paper shows HiTS doing so and HAC spreading its subgoals over the episode. Writes ``timing.json`` and
``timing.png`` (one histogram per algorithm, all its runs pooled) under ``benchmarks/results/Tennis2D-v1/``.
"""

from __future__ import annotations

import argparse
import json
import pathlib
from typing import Any

import numpy as np

RESULTS = pathlib.Path(__file__).resolve().parent / "results" / "Tennis2D-v1"


def subgoal_due_time(
    is_hits: bool, previous_state: tuple[np.ndarray, ...] | None, state: tuple[np.ndarray, ...], step: int
) -> float | None:
    """
    The time (in env steps) at which a subgoal is due, if the ``predict`` call at ``step`` (0-based) changed subgoals.

    HiTS's state is ``(subgoal, time_left, subgoals_used)``; a new timed subgoal (``subgoals_used`` grew) with
    ``Δt`` (a real number) leaves ``time_left = Δt - 1`` after the call and is due at ``step + Δt``. HAC's state is
    ``(goals, counts, needs_goal)``; ``counts[:, 1]`` grows when the lower level hands control back, so the
    previous subgoal ended at ``step``.

    :param is_hits: whether the states are HiTS's (else HAC's)
    :param previous_state: the state before the call (``None`` at the episode's start)
    :param state: the state the call returned
    :param step: env steps taken before the call
    :return: the due time, or ``None`` if no subgoal started (HiTS) or ended (HAC) at this call
    """
    if is_hits:
        used_before = 0 if previous_state is None else int(previous_state[2][0])
        if int(state[2][0]) > used_before:
            return step + float(state[1][0]) + 1.0
        return None
    if previous_state is not None and int(state[1][0, 1]) > int(previous_state[1][0, 1]):
        return float(step)
    return None


def episode_timing(model: Any, env: Any, seed: int) -> tuple[list[float], int | None, int]:
    """
    One deterministic episode: when its subgoals were due, when the racket first touched the ball, its length.

    Only subgoals whose period ends within the episode count, for both algorithms: HiTS's due times after the
    episode's last step and HAC's subgoal cut off by the episode's end are left out; HAC's hand-back that uses
    up the budget is kept.

    :param model: a HiTS or HAC model for Tennis2D-v1
    :param env: a Tennis2D-v1 env
    :param seed: the reset seed
    :return: due times, the contact step (``None`` if the racket never touched the ball), the episode length
    """
    from sb3_hits import HiTS
    from sb3_hits.evaluation import beyond_budget

    is_hits = isinstance(model, HiTS)
    observation, _ = env.reset(seed=seed)
    state: tuple[np.ndarray, ...] | None = None
    due_times: list[float] = []
    contact_step: int | None = None
    step = 0
    while True:
        action, new_state = model.predict(observation, state=state, deterministic=True)
        assert new_state is not None
        # HiTS's call past the budget emits a subgoal that is never pursued; HAC's records the last hand-back.
        due = None if is_hits and beyond_budget(model, new_state) else subgoal_due_time(is_hits, state, new_state, step)
        if due is not None:
            due_times.append(due)
        if beyond_budget(model, new_state):
            break
        state = new_state
        observation, _, terminated, truncated, info = env.step(action)
        step += 1
        if contact_step is None and info.get("racket_hits", 0) > 0:
            contact_step = step
        if terminated or truncated:
            break
    return [due for due in due_times if due <= step], contact_step, step


def timing_differences(model: Any, n_episodes: int, seed: int = 200_000) -> tuple[list[float], int]:
    """
    ``t_a - t_c`` of every subgoal in episodes with a racket contact, and how many episodes had one.

    :param model: a HiTS or HAC model trained on Tennis2D-v1
    :param n_episodes: episodes to run (reset seeds ``seed``, ``seed + 1``, ...)
    :param seed: first reset seed
    """
    import gymnasium as gym

    import sb3_hits_envs  # noqa: F401

    env = gym.make("Tennis2D-v1")
    differences: list[float] = []
    episodes_with_contact = 0
    for episode in range(n_episodes):
        due_times, contact_step, _ = episode_timing(model, env, seed + episode)
        if contact_step is not None:
            episodes_with_contact += 1
            differences += [due - contact_step for due in due_times]
    return differences, episodes_with_contact


def load_run(run: str) -> Any:
    """
    The model of a Tennis2D reproduction run.

    :param run: its name, e.g. ``hits_seed0`` or ``hac_seed1``
    """
    import reproduce

    from sb3_hits import HAC, HiTS

    path = reproduce.checkpoint_files(RESULTS / "checkpoints" / run) / "model.zip"
    if not path.exists():
        raise SystemExit(f"No model at {path}: train it with `benchmarks/reproduce.py run --env Tennis2D-v1`.")
    model_class = HiTS if run.startswith("hits") else HAC
    return model_class.load(path)


def plot(results: dict[str, dict[str, Any]], episode_length: int) -> None:
    """
    One histogram of ``t_a - t_c`` per algorithm.

    :param results: per algorithm, the pooled differences and the number of episodes with contact
    :param episode_length: T, the range of the differences (±T)
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, len(results), figsize=(4.5 * len(results), 3.2), squeeze=False)
    for axis, (algo, result) in zip(axes[0], sorted(results.items())):
        axis.hist(result["differences"], bins=np.arange(-episode_length, episode_length + 1, 10), color="tab:blue")
        axis.axvline(0.0, color="black", lw=0.8)
        axis.set(
            title=f"{algo} ({result['episodes_with_contact']} episodes with contact)",
            xlabel="t_a - t_c (steps)",
            ylabel="subgoals",
        )
    figure.tight_layout()
    figure.savefig(RESULTS / "timing.png", dpi=120)
    plt.close(figure)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", nargs="+", required=True, help="run names, e.g. hits_seed0 hac_seed0")
    parser.add_argument("--episodes", type=int, default=100)
    args = parser.parse_args()
    results: dict[str, dict[str, Any]] = {}
    for run in args.runs:
        differences, with_contact = timing_differences(load_run(run), args.episodes)
        algo = run.rsplit("_seed", 1)[0]
        pooled = results.setdefault(algo, {"runs": [], "differences": [], "episodes_with_contact": 0})
        pooled["runs"].append(run)
        pooled["differences"] += differences
        pooled["episodes_with_contact"] += with_contact
        print(f"{run}: {with_contact}/{args.episodes} episodes with contact, {len(differences)} subgoals", flush=True)
    for algo, result in results.items():
        near = np.mean(np.abs(result["differences"]) <= 10) if result["differences"] else float("nan")
        result["fraction_within_10_steps"] = float(near)
        print(f"{algo}: fraction of subgoals due within 10 steps of the contact {near:.3f}")
    RESULTS.mkdir(parents=True, exist_ok=True)
    command = "python benchmarks/tennis_timing.py --runs " + " ".join(args.runs) + f" --episodes {args.episodes}"
    (RESULTS / "timing.json").write_text(json.dumps({"command": command, "results": results}, indent=1) + "\n")
    import gymnasium as gym

    import sb3_hits_envs  # noqa: F401

    plot(results, int(gym.spec("Tennis2D-v1").max_episode_steps or 500))


if __name__ == "__main__":
    main()
