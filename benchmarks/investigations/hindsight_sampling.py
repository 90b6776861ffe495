"""
How HiTS's HER draws its hindsight goals, compared on MomentumGate-v1 (the learning test's task).

Three options of ``HierarchicalReplayBuffer``, two of the lower level (``low_kwargs``) and one of the higher
(``high_kwargs``):

- ``future_pairs``: (transition, goal) pairs uniform per segment, as the original's stored hindsight copies
  (about ``2k(n - i)/n`` of the ``i``-th of ``n`` transitions), instead of SB3's transition first, then a goal;
- ``fractional_time_left``: relabeled times left ``n - U(0, 1)``, as the original's, instead of whole steps;
- ``stored_copies`` (higher level): batches drawn as the original's buffer held them, each transition with
  ``min(k, m)`` stored hindsight copies, instead of SB3's uniform transitions with a share relabeled.

Each setting trains HiTS with MomentumGate's ``HITS_KWARGS`` for ``--steps`` env steps per seed and evaluates the
deterministic hierarchy on 20 fixed episodes every 2,000 steps (as ``tests/test_learning.py`` does). Writes one
JSON line per run to ``--output`` (appending, so settings can run in parallel processes) and, with ``--report``,
the table ``benchmarks/results/MomentumGate-v1/hindsight_sampling.md`` from those lines.

    python benchmarks/investigations/hindsight_sampling.py --settings sb3 pairs fractional both copies --seeds 0 1 2 3
    python benchmarks/investigations/hindsight_sampling.py --report
"""

from __future__ import annotations

import argparse
import copy
import json
import pathlib
from typing import Any

RESULTS = pathlib.Path(__file__).resolve().parent.parent / "results" / "MomentumGate-v1"
RUNS = RESULTS / "hindsight_sampling.jsonl"
SCRIPT = "benchmarks/investigations/hindsight_sampling.py"
EVAL_EVERY = 2_000
N_EVAL_EPISODES = 20
# {setting: {level's kwargs: its buffer options}}, each level's draw named (the defaults changed since these ran).
SB3_DRAW = {"hindsight_sampling": "transition"}
# The first five ran when the lower level was deterministic while a subgoal was tested (then the default).
DETERMINISTIC = {"deterministic_testing": True}
SETTINGS: dict[str, dict[str, Any]] = {
    "sb3": {"low_kwargs": SB3_DRAW, "high_kwargs": SB3_DRAW, **DETERMINISTIC},
    "pairs": {"low_kwargs": {"hindsight_sampling": "pair"}, "high_kwargs": SB3_DRAW, **DETERMINISTIC},
    "fractional": {"low_kwargs": {**SB3_DRAW, "fractional_time_left": True}, "high_kwargs": SB3_DRAW, **DETERMINISTIC},
    "both": {
        "low_kwargs": {"hindsight_sampling": "pair", "fractional_time_left": True},
        "high_kwargs": SB3_DRAW,
        **DETERMINISTIC,
    },
    "copies": {"low_kwargs": SB3_DRAW, "high_kwargs": {"hindsight_sampling": "copies"}, **DETERMINISTIC},
    # The lower level stochastic while tested, with SB3's draw and with copies at the higher level.
    "stochastic": {"low_kwargs": SB3_DRAW, "high_kwargs": SB3_DRAW, "deterministic_testing": False},
    # HiTS's defaults (the "copies" setting) with the JAX learner at both levels.
    "copies-jax": {
        "low_kwargs": SB3_DRAW,
        "high_kwargs": {"hindsight_sampling": "copies"},
        **DETERMINISTIC,
        "learner": "jax",
    },
    "stochastic-copies": {
        "low_kwargs": SB3_DRAW,
        "high_kwargs": {"hindsight_sampling": "copies"},
        "deterministic_testing": False,
    },
}
# (level, option, its value when the setting does not name it: HiTS's defaults)
COLUMNS = (
    ("low_kwargs", "hindsight_sampling", "transition"),
    ("low_kwargs", "fractional_time_left", False),
    ("high_kwargs", "hindsight_sampling", "copies"),
)


def setting_flags(options: dict[str, Any]) -> str:
    """The table cells of one setting: each level's draw, fractional times, and the testing mode."""
    cells = [str(options.get(level, {}).get(option, unset)) for level, option, unset in COLUMNS]
    cells.append("deterministic" if options.get("deterministic_testing", True) else "stochastic")
    return " | ".join(cells)


def run(setting: str, seed: int, steps: int) -> dict[str, object]:
    """Train one seed with one setting; return its success curve."""
    import gymnasium as gym
    import torch as th

    from sb3_hits import HiTS
    from sb3_hits.evaluation import evaluate_hierarchy
    from sb3_hits_envs.momentum_gate import HITS_KWARGS, MomentumGateEnv

    th.set_num_threads(1)

    def make_env() -> gym.Env:
        return gym.wrappers.TimeLimit(MomentumGateEnv(), max_episode_steps=100)

    kwargs = copy.deepcopy(HITS_KWARGS)
    for key, options in SETTINGS[setting].items():
        kwargs[key] = {**kwargs.get(key, {}), **options} if isinstance(options, dict) else options
    model = HiTS("MultiInputPolicy", make_env(), seed=seed, **kwargs)
    curve = []
    while model.num_timesteps < steps:
        model.learn(EVAL_EVERY, reset_num_timesteps=False)
        curve.append(evaluate_hierarchy(model, make_env(), N_EVAL_EPISODES, seed=10_000)["success_rate"])
    return {"setting": setting, "seed": seed, "steps": steps, "curve": curve}


def report() -> pathlib.Path:
    """Write the markdown table of every recorded run."""
    records = [json.loads(line) for line in RUNS.read_text().splitlines() if line.strip()]
    commands = []
    for setting in SETTINGS:
        seeds = sorted(record["seed"] for record in records if record["setting"] == setting)
        if seeds:
            commands.append(f"    python {SCRIPT} --settings {setting} --seeds {' '.join(map(str, seeds))}")
    lines = [
        "# MomentumGate-v1: HiTS with seven ways of drawing hindsight goals and testing subgoals",
        "",
        "Deterministic success on 20 fixed episodes every 2,000 env steps (runs in `hindsight_sampling.jsonl`).",
        f"Produced by (one process per setting), then `python {SCRIPT} --report`:",
        "",
        *commands,
        "",
        "| setting | lower level's draw | fractional_time_left | higher level's draw | testing | seed "
        "| success every 2k steps | best | seeds reaching 0.8 |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for setting, options in SETTINGS.items():
        flags = setting_flags(options)
        runs = sorted((record for record in records if record["setting"] == setting), key=lambda r: r["seed"])
        reaching = sum(max(record["curve"]) >= 0.8 for record in runs)
        for record in runs:
            curve = " ".join(f"{value:.2f}" for value in record["curve"])
            lines.append(
                f"| {setting} | {flags} | {record['seed']} "
                f"| {curve} | {max(record['curve']):.2f} | {reaching} of {len(runs)} |"
            )
    path = RESULTS / "hindsight_sampling.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--settings", nargs="+", choices=list(SETTINGS), default=[])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--steps", type=int, default=16_000)
    parser.add_argument("--report", action="store_true", help="write the table from the recorded runs")
    args = parser.parse_args()
    for setting in args.settings:
        for seed in args.seeds:
            record = run(setting, seed, args.steps)
            print(json.dumps(record), flush=True)
            with RUNS.open("a") as handle:
                handle.write(json.dumps(record) + "\n")
    if args.report:
        print(f"wrote {report()}")


if __name__ == "__main__":
    main()
