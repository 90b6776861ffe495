"""
Subgoal-budget sweep (the paper's Fig. S5): final success of HiTS and HAC as a function of the subgoal budget.

    python benchmarks/budget_sweep.py run --env Platforms-v1 --algos hits hac --budgets 5 10 20 40 \\
        --seeds 0 1 2 --steps 1500000 --eval-every 25000
    python benchmarks/budget_sweep.py report --env Platforms-v1 --algos hits hac --budgets 5 10 20 40

Only the budget changes; Δt_max (HiTS) and the lower level's action limit (HAC) follow it as ``T / budget``, as
in the paper's sweep, because the hyperparameter files leave both to be derived. Each (algo, budget) is a
:mod:`reproduce` run tagged ``budget<k>`` (the file's own budget reuses the untagged runs), so every run
checkpoints and resumes like the others and appears in ``reproduce.py report`` too. ``report`` averages each
seed's last ``--last`` evaluations and writes ``budget_sweep.png`` and ``budget_sweep.md`` under
``benchmarks/results/<env>/``.
"""

from __future__ import annotations

import argparse
import multiprocessing
import pathlib
import sys
from typing import Any

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import reproduce


def budget_tag(algo: str, env_id: str, budget: int) -> str:
    """The run tag of one budget: none for the hyperparameter file's own budget (the main runs)."""
    default = reproduce.load_settings(algo, env_id).get("subgoal_budget")
    return "" if budget == default else f"budget{budget}"


def sweep_jobs(args: argparse.Namespace) -> list[dict[str, Any]]:
    """One :func:`reproduce.run_seed` job per (algo, budget, seed)."""
    jobs = []
    for algo in args.algos:
        for budget in args.budgets:
            tag = budget_tag(algo, args.env, budget)
            for seed in args.seeds:
                jobs.append(
                    {
                        "algo": algo,
                        "env": args.env,
                        "seed": seed,
                        "steps": args.steps,
                        "eval_every": args.eval_every,
                        "eval_episodes": args.eval_episodes,
                        "hyperparams": None,
                        "learner": "FastSAC",
                        "tag": tag,
                        "overrides": [f"subgoal_budget={budget}"] if tag else [],
                    }
                )
    return jobs


def final_values(env_id: str, algo: str, budget: int, last: int) -> list[float]:
    """Each seed's mean over its last ``last`` evaluations (success rate, or return on return envs)."""
    tag = budget_tag(algo, env_id, budget)
    name = f"{algo}-{tag}" if tag else algo
    metric = "mean_return" if env_id in reproduce.RETURN_ENVS else "success_rate"
    seeds = reproduce.read_runs(env_id).get(name, {})
    return [float(np.mean([row[metric] for row in rows[-last:]])) for rows in seeds.values()]


def report(env_id: str, algos: list[str], budgets: list[int], last: int) -> str:
    """Plot and tabulate final performance against the budget; return the table."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metric = "return" if env_id in reproduce.RETURN_ENVS else "success rate"
    lines = [
        f"# {env_id}: subgoal-budget sweep (mean ± std over seeds of each seed's last {last} evaluations)",
        "",
        "| algo | " + " | ".join(f"budget {budget}" for budget in budgets) + " |",
        "|---|" + "---|" * len(budgets),
    ]
    figure, axis = plt.subplots(figsize=(5, 3.5))
    for algo in algos:
        cells, means, stds, shown = [], [], [], []
        for budget in budgets:
            values = final_values(env_id, algo, budget, last)
            if not values:
                cells.append("–")
                continue
            cells.append(f"{np.mean(values):.3f} ± {np.std(values):.3f} ({len(values)} seeds)")
            means.append(np.mean(values))
            stds.append(np.std(values))
            shown.append(budget)
        lines.append(f"| {algo} | " + " | ".join(cells) + " |")
        if shown:
            axis.errorbar(shown, means, yerr=stds, marker="o", capsize=3, label=algo)
    axis.set(xscale="log", xlabel="subgoal budget", ylabel=metric, title=f"{env_id}: budget sweep")
    axis.set_xticks(budgets, [str(budget) for budget in budgets])
    axis.grid(alpha=0.3)
    axis.legend()
    figure.tight_layout()
    folder = reproduce.RESULTS / env_id
    folder.mkdir(parents=True, exist_ok=True)
    figure.savefig(folder / "budget_sweep.png", dpi=120)
    table = "\n".join([*lines, "", "Steps reached per run: see `table.md` (`reproduce.py report`).", ""])
    (folder / "budget_sweep.md").write_text(table)
    return table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    for name in ("run", "report"):
        command = commands.add_parser(name)
        command.add_argument("--env", default="Platforms-v1")
        command.add_argument("--algos", nargs="+", default=["hits", "hac"], choices=["hits", "hac", "hac_time"])
        command.add_argument("--budgets", nargs="+", type=int, default=[5, 10, 20, 40])
        if name == "run":
            command.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
            command.add_argument("--steps", type=int, required=True)
            command.add_argument("--eval-every", type=int, default=25_000)
            command.add_argument("--eval-episodes", type=int, default=10)
            command.add_argument("--workers", type=int, default=2)
        else:
            command.add_argument("--last", type=int, default=5, help="evaluations averaged per seed")
    args = parser.parse_args()
    if any(budget < 1 for budget in args.budgets):
        parser.error(f"Subgoal budgets must be >= 1, got {args.budgets}.")
    if args.command == "report":
        print(report(args.env, args.algos, args.budgets, args.last))
        return
    jobs = sweep_jobs(args)
    with multiprocessing.get_context("spawn").Pool(min(args.workers, len(jobs)), maxtasksperchild=1) as pool:
        for message in pool.imap_unordered(reproduce.run_seed, jobs):
            print(message, flush=True)


if __name__ == "__main__":
    main()
