"""
Subgoal-budget sweep (the paper's Fig. S5): final success of HiTS and HAC as a function of the subgoal budget.

    python benchmarks/budget_sweep.py run --env Platforms-v1 --algos hits hac --budgets 5 10 20 40 \\
        --seeds 0 1 2 --steps 1500000 --eval-every 25000
    python benchmarks/budget_sweep.py report --env Platforms-v1 --algos hits hac --budgets 5 10 20 40

Only the budget changes; Δt_max (HiTS) and the lower level's action limit (HAC) follow it as ``T / budget``, as
in the paper's sweep (an env whose entry fixes ``delta_t_max`` or ``max_actions`` is refused). Each (algo,
budget), the file's own budget included, is a :mod:`reproduce` run tagged ``budget<k>``, so all points share
steps and evaluation schedule, and every run checkpoints and resumes like the others and appears in
``reproduce.py report`` too. ``report`` averages each seed's last ``--last`` evaluations and writes
``budget_sweep.png`` and ``budget_sweep.md`` under ``benchmarks/results/<env>/``.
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


def budget_tag(budget: int) -> str:
    """The run tag of one point of the sweep (``budget10``)."""
    return f"budget{budget}"


def check_budget_scales_time(algo: str, env_id: str) -> None:
    """
    Refuse an env whose entry fixes the time scale: the sweep needs Δt_max or H to follow ``T / budget``.

    :param algo: ``hits``, ``hac`` or ``hac_time``
    :param env_id: the env to sweep

    :raises ValueError: naming the key that prevents the sweep
    """
    settings = reproduce.load_settings(algo, env_id)
    for key in ("delta_t_max", "max_actions"):
        if settings.get(key) is not None:
            raise ValueError(
                f"{env_id}'s {algo} entry fixes {key}={settings[key]}: a budget sweep needs it derived as T / budget. "
                "Remove it from the yml (or pass a file without it) to sweep this env."
            )


def sweep_jobs(args: argparse.Namespace) -> list[dict[str, Any]]:
    """
    One :func:`reproduce.run_seed` job per (algo, budget, seed).

    :param args: the ``run`` command's arguments
    """
    jobs = []
    for algo in args.algos:
        check_budget_scales_time(algo, args.env)
        for budget in args.budgets:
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
                        "tag": budget_tag(budget),
                        "overrides": [f"subgoal_budget={budget}"],
                    }
                )
    return jobs


def final_values(env_id: str, algo: str, budget: int, last: int) -> list[float]:
    """
    Each seed's mean over its last ``last`` evaluations (success rate, or return on return envs).

    :param env_id: the swept env
    :param algo: ``hits``, ``hac`` or ``hac_time``
    :param budget: one point of the sweep
    :param last: evaluations averaged per seed
    """
    name = f"{algo}-{budget_tag(budget)}"
    metric = "mean_return" if env_id in reproduce.RETURN_ENVS else "success_rate"
    seeds = reproduce.read_runs(env_id).get(name, {})
    return [float(np.mean([row[metric] for row in rows[-last:]])) for rows in seeds.values()]


def report(env_id: str, algos: list[str], budgets: list[int], last: int) -> str:
    """
    Plot and tabulate final performance against the budget.

    :param env_id: the swept env
    :param algos: algorithms to draw
    :param budgets: the sweep's budgets
    :param last: evaluations averaged per seed
    :return: the markdown table
    """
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
    plt.close(figure)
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
