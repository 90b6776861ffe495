"""
HiTS's defaults on dynamic tasks nobody tuned for, against SAC+HER (benchmarks/timing_tasks.py).

Each run trains one setting on one task for one seed and evaluates the deterministic policy every
``--eval-every`` steps on fixed episodes; between evaluations it records what the diagnostics tool measures
(:mod:`sb3_hits.diagnostics`). A finished run's JSON is skipped on the next call, so a command can be repeated
after an interruption. Results: ``benchmarks/results/own_env/<task>/<setting>_seed<k>.json`` and ``table.md``.

    python benchmarks/own_env_defaults.py run --task DoorTiming-v0 --setting hits --seeds 0 1 2 --steps 100000
    python benchmarks/own_env_defaults.py report
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import timing_tasks  # (registers the tasks)

RESULTS = Path(__file__).resolve().parent / "results" / "own_env"
EVAL_SEED = 100_000
# Evaluations up to one episode past a checkpoint count as at the checkpoint (the longest task has T = 150).
STEP_TOLERANCE = 1_000
# What a user sets on both algorithms in the trial and the guide: the network, learning rate and batch.
USER_LEARNER = {"learning_rate": 1e-3, "batch_size": 256, "policy_kwargs": {"net_arch": [64, 64]}}


def make_hits(env_id: str, seed: int, learner: str, **hits_kwargs: Any) -> Any:
    """HiTS on its defaults with the user's network, learning rate and batch, plus ``hits_kwargs``."""
    from sb3_hits import HiTS

    learner_kwargs = {**USER_LEARNER, **hits_kwargs.pop("learner_kwargs", {})}
    return HiTS("MultiInputPolicy", env_id, seed=seed, learner=learner, learner_kwargs=learner_kwargs, **hits_kwargs)


def make_sac_her(env_id: str, seed: int, learner: str) -> Any:
    """
    SAC with SB3's ``HerReplayBuffer`` (k=4, future) and the user's network, learning rate and batch: SB3's SAC
    (``learner="torch"``) or the JAX learner of the hierarchies' levels (``"jax"``). It trains as the hierarchies
    do, after every episode, one gradient step per env step of the episode; training starts after 1,000 steps
    (SB3's HER cannot sample before the first episode ends).
    """
    import gymnasium as gym
    from stable_baselines3 import SAC, HerReplayBuffer

    sac_class = SAC
    if learner == "jax":
        from sb3_hits.jax_sac import JaxSAC

        sac_class = JaxSAC
    return sac_class(
        "MultiInputPolicy",
        gym.make(env_id),
        replay_buffer_class=HerReplayBuffer,
        learning_starts=1000,
        train_freq=(1, "episode"),
        gradient_steps=-1,
        seed=seed,
        **USER_LEARNER,
    )


def time_limit(env_id: str) -> int:
    import gymnasium as gym

    limit = gym.spec(env_id).max_episode_steps
    assert limit is not None, f"{env_id} is registered with a time limit"
    return limit


# Setting name → model factory ``(env_id, seed, learner)``. "hits" is HiTS on its defaults; the others are what
# the guide recommended before (a budget of 10), the alternatives the defaults were chosen among (on
# DoorTiming-v0 only), and the lower level kept stochastic while tested (as Platforms-v1's yml entry has it).
# ``--learner jax`` runs both HiTS's levels and SAC+HER on the JAX SAC.
SETTINGS: dict[str, Callable[[str, int, str], Any]] = {
    "hits": make_hits,
    "hits-budget10": lambda env_id, seed, learner: make_hits(env_id, seed, learner, subgoal_budget=10),
    "hits-gs1": lambda env_id, seed, learner: make_hits(env_id, seed, learner, learner_kwargs={"gradient_steps": 1.0}),
    "hits-dt-half-T": lambda env_id, seed, learner: make_hits(
        env_id, seed, learner, delta_t_max=time_limit(env_id) / 2
    ),
    "hits-dt-third-T": lambda env_id, seed, learner: make_hits(
        env_id, seed, learner, delta_t_max=time_limit(env_id) / 3
    ),
    "hits-stochastic-testing": lambda env_id, seed, learner: make_hits(
        env_id, seed, learner, deterministic_testing=False
    ),
    "sac-her": make_sac_her,
}


def evaluate(model: Any, env_id: str, n_episodes: int) -> dict[str, float]:
    """Deterministic success rate on fixed episodes; for HiTS also the diagnostics of those episodes."""
    import gymnasium as gym

    from sb3_hits import HiTS
    from sb3_hits.diagnostics import diagnose

    env = gym.make(env_id)
    if isinstance(model, HiTS):
        diagnosis = diagnose(model, env, n_episodes, deterministic=True, seed=EVAL_SEED)
        return {key: value for key, value in diagnosis.as_dict().items() if isinstance(value, float)}
    successes = []
    for episode in range(n_episodes):
        observation, _ = env.reset(seed=EVAL_SEED + episode)
        success, done = False, False
        while not done:
            action, _ = model.predict(observation, deterministic=True)
            observation, _, terminated, truncated, info = env.step(action)
            success |= bool(info.get("is_success", False))
            done = terminated or truncated
        successes.append(success)
    return {"success_rate": float(np.mean(successes))}


def run_path(task: str, setting: str, seed: int) -> Path:
    return RESULTS / task / f"{setting}_seed{seed}.json"


def run_one(task: str, setting: str, seed: int, steps: int, eval_every: int, eval_episodes: int, learner: str) -> None:
    """Train one seed, evaluating every ``eval_every`` steps; writes the JSON when done (skips a finished one)."""
    import torch

    torch.set_num_threads(1)
    path = run_path(task, setting, seed)
    if path.exists() and json.loads(path.read_text())["steps"] >= steps:
        print(f"{path.name}: done")
        return
    model = SETTINGS[setting](task, seed, learner)
    rows: list[dict[str, float]] = []
    start = time.time()
    while model.num_timesteps < steps:
        model.learn(eval_every, reset_num_timesteps=False)
        row = {
            "steps": int(model.num_timesteps),
            "minutes": (time.time() - start) / 60,
            **evaluate(model, task, eval_episodes),
        }
        rows.append(row)
        print(
            f"{task} {setting} seed {seed}: " + ", ".join(f"{key} {value:.3g}" for key, value in row.items()),
            flush=True,
        )
    record = {
        "task": task,
        "setting": setting,
        "seed": seed,
        "learner": learner if not setting.startswith("sac") or learner == "jax" else "SB3 SAC",
        "steps": steps,
        "eval_every": eval_every,
        "eval_episodes": eval_episodes,
        "command": " ".join(["python", "benchmarks/own_env_defaults.py", *sys.argv[1:]]),
        "rows": rows,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record, indent=1))


def load_runs() -> list[dict[str, Any]]:
    return [json.loads(path.read_text()) for path in sorted(RESULTS.glob("*/*.json"))]


def success_at(record: dict[str, Any], steps: int) -> float | None:
    """
    Success rate at the last evaluation at or before ``steps`` (``None`` if the run has not got there); SAC+HER
    evaluates at the end of the episode that crosses an evaluation step, so a few steps past it count too.
    """
    reached = [row for row in record["rows"] if row["steps"] <= steps + STEP_TOLERANCE]
    if record["rows"][-1]["steps"] < steps - STEP_TOLERANCE or not reached:
        return None
    return reached[-1]["success_rate"]


def compact_table(runs: list[dict[str, Any]], checkpoints: list[int], settings: tuple[str, ...]) -> list[str]:
    """One row per task: each setting's mean success at each checkpoint (seeds in the header)."""
    header = "| task | " + " | ".join(f"{setting} at {steps:,}" for setting in settings for steps in checkpoints) + " |"
    lines = [header, "|---|" + "---|" * (len(settings) * len(checkpoints))]
    for task in sorted({run["task"] for run in runs}):
        cells = []
        for setting in settings:
            group = [run for run in runs if run["task"] == task and run["setting"] == setting]
            for steps in checkpoints:
                values = [value for value in (success_at(run, steps) for run in group) if value is not None]
                cells.append(f"{np.mean(values):.2f} ({len(values)})" if values else "–")
        lines.append(f"| {task} | " + " | ".join(cells) + " |")
    return lines


def report(checkpoints: list[int]) -> str:
    """Markdown table: per task and setting, mean ± std of the seeds' success at each checkpoint."""
    runs = load_runs()
    lines = [
        "# HiTS's defaults on tasks nobody tuned for, against SAC+HER",
        "",
        "Deterministic success rate on fixed evaluation episodes (20 per evaluation), mean ± std over seeds (each",
        "seed's value in brackets). Both algorithms get what a user sets on either: the network [64, 64], learning",
        "rate 1e-3 and batch 256. `hits` is HiTS on its defaults otherwise; `hits-<change>` changes one default;",
        "`sac-her` is SAC with SB3's `HerReplayBuffer` (k = 4, future), trained as the hierarchies are, after every",
        "episode with one gradient step per env step. The learner column names the SAC implementation of both.",
        "The defaults were chosen on " + ", ".join(timing_tasks.TUNING_TASKS) + " only; the other tasks were kept",
        "out of that choice.",
        "",
        "Summary, HiTS on its defaults against SAC+HER: mean success (number of seeds).",
        "",
        *compact_table(runs, checkpoints, ("hits", "sac-her")),
        "",
        "Every run:",
        "",
        "| task | setting | learner | seeds | "
        + " | ".join(f"{steps:,} steps" for steps in checkpoints)
        + " | min per 1e5 |",
        "|---|---|---|---|" + "---|" * len(checkpoints) + "---|",
    ]
    keys = sorted({(run["task"], run["setting"], run["learner"]) for run in runs})
    for task, setting, learner in keys:
        group = [run for run in runs if (run["task"], run["setting"], run["learner"]) == (task, setting, learner)]
        cells = []
        for steps in checkpoints:
            values = [value for value in (success_at(run, steps) for run in group) if value is not None]
            if not values:
                cells.append("–")
                continue
            seeds = ", ".join(f"{value:.2f}" for value in values)
            cells.append(f"{np.mean(values):.2f} ± {np.std(values):.2f} ({seeds})")
        minutes = np.mean([run["rows"][-1]["minutes"] / run["rows"][-1]["steps"] * 1e5 for run in group])
        lines.append(f"| {task} | {setting} | {learner} | {len(group)} | " + " | ".join(cells) + f" | {minutes:.1f} |")
    lines += [
        "",
        "What the HiTS runs' levels do at their last evaluation (sb3_hits.diagnose on the evaluation episodes; mean",
        "over seeds): timed subgoals achieved when due, the mean Δt chosen (of Δt_max), subgoals per episode, and",
        "the share of episodes that the subgoal budget ended before T.",
        "",
        "| task | setting | learner | success | subgoals achieved | mean Δt (Δt_max) | subgoals per episode "
        "| ended by the budget |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for task, setting, learner in keys:
        group = [run for run in runs if (run["task"], run["setting"], run["learner"]) == (task, setting, learner)]
        last = [run["rows"][-1] for run in group]
        if "mean_delta_t" not in last[0]:
            continue
        achieved = [row["subgoal_achievement_rate"] for row in last if row.get("subgoal_achievement_rate") is not None]
        lines.append(
            f"| {task} | {setting} | {learner} | {np.mean([row['success_rate'] for row in last]):.2f} | "
            f"{np.mean(achieved) if achieved else float('nan'):.2f} | "
            f"{np.mean([row['mean_delta_t'] for row in last]):.1f} ({last[0]['delta_t_max']:.0f}) | "
            f"{np.mean([row['subgoals_per_episode'] for row in last]):.1f} | "
            f"{np.mean([row['budget_ended'] for row in last]):.2f} |"
        )
    lines += ["", "Produced by:", ""]
    lines += sorted({f"    {run['command']}" for run in runs})
    return "\n".join(lines) + "\n"


def plot(path: Path, settings: tuple[str, ...] = ("hits", "sac-her", "hits-budget10")) -> None:
    """Success against steps per task (mean ± std over seeds) of the given settings."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = load_runs()
    tasks = sorted({run["task"] for run in runs})
    figure, axes = plt.subplots(1, len(tasks), figsize=(4 * len(tasks), 3.2), sharey=True, squeeze=False)
    for axis, task in zip(axes[0], tasks):
        for setting in settings:
            group = [run for run in runs if run["task"] == task and run["setting"] == setting]
            if not group:
                continue
            length = min(len(run["rows"]) for run in group)
            steps = np.array([row["steps"] for row in group[0]["rows"][:length]])
            values = np.array([[row["success_rate"] for row in run["rows"][:length]] for run in group])
            mean, std = values.mean(axis=0), values.std(axis=0)
            (line,) = axis.plot(steps, mean, label=f"{setting} ({len(group)} seeds)")
            axis.fill_between(steps, mean - std, mean + std, color=line.get_color(), alpha=0.2)
        title = task + (" (defaults chosen here)" if task in timing_tasks.TUNING_TASKS else "")
        axis.set(title=title, xlabel="env steps", ylim=(-0.05, 1.05))
        axis.legend(fontsize=7)
    axes[0][0].set_ylabel("success rate (deterministic)")
    figure.tight_layout()
    figure.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", help="train settings × seeds on a task (finished runs are skipped)")
    run.add_argument("--task", required=True, choices=sorted(timing_tasks.TASKS))
    run.add_argument("--setting", required=True, choices=sorted(SETTINGS))
    run.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    run.add_argument("--steps", type=int, default=100_000)
    run.add_argument("--eval-every", type=int, default=10_000)
    run.add_argument("--eval-episodes", type=int, default=20)
    run.add_argument(
        "--learner", choices=["torch", "jax"], default="torch", help="HiTS's levels' and SAC+HER's (torch: SB3's SAC)"
    )
    table = commands.add_parser("report", help="write benchmarks/results/own_env/table.md and curves.png")
    table.add_argument("--checkpoints", type=int, nargs="+", default=[20_000, 40_000, 60_000])
    args = parser.parse_args(argv)
    if args.command == "run":
        for seed in args.seeds:
            run_one(args.task, args.setting, seed, args.steps, args.eval_every, args.eval_episodes, args.learner)
    else:
        text = report(args.checkpoints)
        (RESULTS / "table.md").write_text(text)
        plot(RESULTS / "curves.png")
        print(text)


if __name__ == "__main__":
    main()
