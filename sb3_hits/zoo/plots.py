"""Learning curves from rl-zoo run folders: mean ± std over runs (seeds) of the evaluations' success or return."""

from __future__ import annotations

import pathlib
import re
from dataclasses import dataclass

import numpy as np

from sb3_hits.zoo.evaluation import default_metric
from sb3_hits.zoo.hyperparams import ZooError


@dataclass
class Curve:
    """One algorithm's runs on one env, on common evaluation steps."""

    algo: str
    env_id: str
    steps: np.ndarray
    values: np.ndarray  # (n_runs, n_steps)

    @property
    def mean(self) -> np.ndarray:
        return self.values.mean(axis=0)

    @property
    def std(self) -> np.ndarray:
        return self.values.std(axis=0)


def run_folders(log_folder: str | pathlib.Path, algo: str, env_id: str) -> list[pathlib.Path]:
    """rl-zoo's run folders ``<log folder>/<algo>/<env>_<n>`` that hold an ``evaluations.npz``."""
    pattern = re.compile(rf"{re.escape(env_id)}_\d+")
    folder = pathlib.Path(log_folder) / algo
    if not folder.is_dir():
        return []
    return sorted(
        path for path in folder.iterdir() if pattern.fullmatch(path.name) and (path / "evaluations.npz").is_file()
    )


def read_run(path: pathlib.Path, metric: str) -> tuple[np.ndarray, np.ndarray]:
    """
    One run's evaluation steps and metric (mean over its evaluation episodes).

    :param path: the run folder
    :param metric: ``"success"`` or ``"return"``
    :return: steps and values
    """
    data = np.load(path / "evaluations.npz")
    if metric == "success":
        if "successes" not in data or len(data["successes"]) != len(data["timesteps"]):
            raise ZooError(f"{path / 'evaluations.npz'} has no success rates: plot --metric return.")
        values = np.asarray(data["successes"], dtype=np.float64).mean(axis=1)
    else:
        values = np.asarray(data["results"], dtype=np.float64).mean(axis=1)
    return np.asarray(data["timesteps"]), values


def collect_curve(log_folder: str | pathlib.Path, algo: str, env_id: str, metric: str) -> Curve | None:
    """
    The runs of one algorithm on one env, interpolated onto the evaluation steps of the shortest run.

    :return: the curve, or ``None`` without runs
    """
    runs = [read_run(path, metric) for path in run_folders(log_folder, algo, env_id)]
    runs = [(steps, values) for steps, values in runs if len(steps) > 0]
    if not runs:
        return None
    last_common = min(steps[-1] for steps, _ in runs)
    grid = min((steps for steps, _ in runs), key=len)
    grid = grid[grid <= last_common]
    values = np.stack([np.interp(grid, steps, run_values) for steps, run_values in runs])
    return Curve(algo, env_id, grid, values)


def plot_learning_curves(
    log_folder: str | pathlib.Path,
    env_ids: list[str],
    algos: list[str],
    output: str | pathlib.Path,
    metric: str | None = None,
) -> list[Curve]:
    """
    Plot one panel per env, one line (mean, ± std shaded) per algorithm, into one PNG.

    :param log_folder: rl-zoo's log folder (``-f``)
    :param env_ids: the envs
    :param algos: the algorithms
    :param output: the PNG file
    :param metric: ``"success"`` or ``"return"`` (default: each env's objective)
    :return: the plotted curves
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, len(env_ids), figsize=(5.5 * len(env_ids), 3.8), squeeze=False)
    curves = []
    for axis, env_id in zip(axes[0], env_ids):
        env_metric = metric or default_metric(env_id)
        for algo in algos:
            curve = collect_curve(log_folder, algo, env_id, env_metric)
            if curve is None:
                continue
            curves.append(curve)
            axis.plot(curve.steps, curve.mean, marker="o", markersize=3, label=f"{algo} ({len(curve.values)} runs)")
            low, high = curve.mean - curve.std, curve.mean + curve.std
            if env_metric == "success":  # a rate stays in [0, 1]
                low, high = np.clip(low, 0.0, 1.0), np.clip(high, 0.0, 1.0)
            axis.fill_between(curve.steps, low, high, alpha=0.2)
        ylabel = "success rate" if env_metric == "success" else "return"
        axis.set(title=env_id, xlabel="env steps", ylabel=f"{ylabel} (deterministic)")
        axis.grid(alpha=0.3)
        if axis.lines:
            axis.legend()
    if not curves:
        plt.close(figure)
        searched = ", ".join(f"{pathlib.Path(log_folder) / algo}/<env>_<n>" for algo in algos)
        raise ZooError(f"No evaluations.npz found for {', '.join(env_ids)} under {searched}: train with --eval-freq.")
    figure.tight_layout()
    output = pathlib.Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(output, dpi=120)
    plt.close(figure)
    return curves
