"""
``sb3-hits``: train, run, tune and plot HiTS, HAC and SAC+HER through rl-zoo (``pip install "sb3-hits[zoo]"``).

    sb3-hits train --algo hits --env MomentumGate-v1 -n 20000 --seed 0 --eval-freq 2000
    sb3-hits enjoy --algo hits --env MomentumGate-v1 --video hits.gif
    sb3-hits tune  --algo hits --env MomentumGate-v1 -n 10000 --n-trials 20 --n-seeds 3 --storage study.log
    sb3-hits plot  --env MomentumGate-v1 --algo hits sac -o curves.png
    sb3-hits check-env --env MomentumGate-v1 --subgoal-budget 10
    sb3-hits diagnose  --env MomentumGate-v1 --model logs/hits/MomentumGate-v1_1/MomentumGate-v1.zip

Runs live in rl-zoo's folders (``<log folder>/<algo>/<env>_<n>/``); hyperparameters come from
``rl_zoo_hyperparams/<algo>.yml`` (installed with the package) unless ``--conf-file`` says otherwise.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
from collections.abc import Sequence
from typing import Any

ALGO_NAMES = ("hits", "hac", "sac")


def find_hyperparams_dir() -> pathlib.Path:
    """
    The folder of the default rl-zoo hyperparameter files: ``rl_zoo_hyperparams/`` at the top of a source checkout,
    installed as ``sb3_hits/rl_zoo_hyperparams/`` by a wheel (``package-dir`` in pyproject.toml).

    :return: the folder (the checkout's when neither exists, so that the error names the expected place)
    """
    package_dir = pathlib.Path(__file__).resolve().parent
    installed = package_dir / "rl_zoo_hyperparams"
    return installed if installed.is_dir() else package_dir.parent / "rl_zoo_hyperparams"


HYPERPARAMS_DIR = find_hyperparams_dir()


class CliError(Exception):
    """A mistake on the command line, printed without a traceback."""


# ---------------------------------------------------------------------------------------------- argument helpers
def parse_key_values(items: Sequence[str] | None) -> dict[str, Any] | None:
    """
    ``key:value`` pairs as rl-zoo's ``-params`` reads them (the value is Python, e.g. ``dict(net_arch=[64])``);
    a value that is not Python (``high_reward:return``) stays a string.

    :param items: the pairs
    :return: the dict, or ``None`` without pairs
    """
    if not items:
        return None
    import torch.nn as nn

    result = {}
    for item in items:
        key, separator, value = item.partition(":")
        if not separator or not key:
            raise CliError(f"Expected key:value, got {item!r}.")
        try:
            result[key] = eval(value, {"dict": dict, "nn": nn})
        except (NameError, SyntaxError):
            result[key] = value
    return result


def _env_options(parser: argparse.ArgumentParser) -> None:
    """The env, where runs live and how the process runs: shared by the commands that load a model."""
    parser.add_argument("--env", required=True, help="environment id, e.g. Drawbridge-v1")
    parser.add_argument("-f", "--log-folder", default="logs", help="rl-zoo log folder (default: logs)")
    parser.add_argument("--gym-packages", nargs="+", default=[], help="modules to import that register envs")
    parser.add_argument("--env-kwargs", nargs="+", metavar="KEY:VALUE", help="keyword arguments of the env")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    parser.add_argument("--device", default="auto", help="PyTorch device (default: auto)")
    parser.add_argument("--num-threads", type=int, default=1, help="PyTorch threads (default: 1)")


def _common(parser: argparse.ArgumentParser, conf: bool = True) -> None:
    parser.add_argument("--algo", required=True, choices=ALGO_NAMES, help="algorithm (sac: SAC+HER)")
    _env_options(parser)
    parser.add_argument("--verbose", type=int, default=1, help="0: quiet, 1: info, 2: debug")
    if conf:
        parser.add_argument(
            "-conf", "--conf-file", default=None, help="hyperparameter yaml (default: rl_zoo_hyperparams/<algo>.yml)"
        )
        parser.add_argument(
            "-params",
            "--hyperparams",
            nargs="+",
            metavar="KEY:VALUE",
            help="override hyperparameters: learning_rate:1e-3 (every level), high.tau:0.01, subgoal_budget:5",
        )
        parser.add_argument(
            "--progress", action=argparse.BooleanOptionalAction, default=True, help="progress bar (default: on)"
        )


def build_parser() -> argparse.ArgumentParser:
    """The ``sb3-hits`` argument parser."""
    parser = argparse.ArgumentParser(
        prog="sb3-hits", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    commands = parser.add_subparsers(
        dest="command", required=True, metavar="{train,enjoy,tune,plot,check-env,diagnose}"
    )

    train = commands.add_parser("train", help="train a model (rl-zoo's ExperimentManager)")
    _common(train)
    train.add_argument("-n", "--n-timesteps", type=int, default=-1, help="env steps (default: the entry's)")
    train.add_argument("-tb", "--tensorboard-log", default="", help="TensorBoard folder")
    train.add_argument("--eval-freq", type=int, default=10_000, help="evaluate every N steps (-1: never)")
    train.add_argument("--eval-episodes", type=int, default=10, help="episodes per evaluation")
    train.add_argument("--save-freq", type=int, default=-1, help="checkpoint every N steps (-1: never)")
    train.add_argument("-i", "--trained-agent", default="", help="zip of a model to continue training")
    train.add_argument("--save-replay-buffer", action="store_true", help="save the replay buffers too")

    enjoy = commands.add_parser("enjoy", help="run a saved model, render it or record a video")
    _common(enjoy, conf=False)
    enjoy.add_argument("--model", default=None, help="model zip (default: the latest run's final model)")
    enjoy.add_argument("--exp-id", type=int, default=0, help="run number <env>_<n> (default 0: the latest)")
    enjoy.add_argument("--load-best", action="store_true", help="the run's best model")
    enjoy.add_argument("--load-checkpoint", type=int, default=None, help="the run's checkpoint at N steps")
    enjoy.add_argument("-n", "--n-episodes", type=int, default=5, help="episodes (default: 5)")
    enjoy.add_argument("--stochastic", action="store_true", help="sample actions instead of taking the mean")
    shown = enjoy.add_mutually_exclusive_group()
    shown.add_argument("--render", action="store_true", help="show the env (its 'human' render mode)")
    shown.add_argument("--video", default=None, metavar="FILE", help="record frames to a .gif or .mp4")

    tune = commands.add_parser("tune", help="Optuna search; workers sharing --storage work on one study")
    _common(tune)
    tune.add_argument("-n", "--n-timesteps", type=int, default=-1, help="env steps per seed (default: the entry's)")
    tune.add_argument("--n-trials", type=int, default=10, help="trials of this worker (0: only report the study)")
    tune.add_argument("--max-total-trials", type=int, default=None, help="stop when the study has this many trials")
    tune.add_argument("--n-seeds", type=int, default=3, help="seeds per trial (default: 3)")
    tune.add_argument("--n-evaluations", type=int, default=None, help="evaluations per seed (default: 1 per 1e5 steps)")
    tune.add_argument("--eval-episodes", type=int, default=10, help="episodes per evaluation")
    tune.add_argument(
        "--objective-range",
        type=int,
        nargs=2,
        metavar=("FIRST", "LAST"),
        default=None,
        help="env steps whose evaluations the objective averages (default: the second half)",
    )
    tune.add_argument("--metric", choices=("success", "return"), default=None, help="default: the env's objective")
    tune.add_argument("--tune-budget", type=int, nargs=2, metavar=("MIN", "MAX"), help="also tune the subgoal budget")
    tune.add_argument(
        "--storage",
        default=None,
        help="SQLite file (.db), journal file (.log) or Optuna storage URL "
        "(default: <log folder>/<algo>/<env>_optuna.db)",
    )
    tune.add_argument("--study-name", default=None, help="default: <algo>-<env>")
    tune.add_argument("--sampler", choices=("tpe", "random"), default="tpe")
    tune.add_argument("--pruner", choices=("median", "halving", "none"), default="median")
    tune.add_argument("--n-startup-trials", type=int, default=5, help="random trials before TPE and pruning")
    tune.add_argument("--sampler-seed", type=int, default=None, help="default: random (workers explore differently)")
    tune.add_argument("--n-jobs", type=int, default=1, help="trials run in parallel threads of this process")

    plot = commands.add_parser("plot", help="learning curves (mean ± std over runs) from the runs' evaluations")
    plot.add_argument("--env", nargs="+", required=True, help="environment id(s): one panel each")
    plot.add_argument("--algo", nargs="+", choices=ALGO_NAMES, default=list(ALGO_NAMES))
    plot.add_argument("-f", "--log-folder", default="logs", help="rl-zoo log folder (default: logs)")
    plot.add_argument("--metric", choices=("success", "return"), default=None, help="default: the env's objective")
    plot.add_argument("-o", "--output", default="learning_curves.png", help="PNG file")
    check = commands.add_parser("check-env", help="check an env for hierarchical use: spaces, rewards, subgoals")
    check.add_argument("--env", required=True, help="environment id")
    check.add_argument("--gym-packages", nargs="+", default=[], help="modules to import that register envs")
    check.add_argument("--subgoal-budget", type=int, default=None, help="the budget you will train with")
    check.add_argument("--delta-t-max", type=float, default=None, help="the Δt_max you will train with")
    check.add_argument("--n-steps", type=int, default=2000, help="random-action steps measured (default: 2000)")
    check.add_argument("--seed", type=int, default=0, help="seed of the random episodes")
    check.add_argument("--num-threads", type=int, default=1, help=argparse.SUPPRESS)

    diagnose = commands.add_parser("diagnose", help="what a saved HiTS model's levels do, and what is wrong")
    _env_options(diagnose)
    diagnose.set_defaults(algo="hits")
    diagnose.add_argument("--model", default=None, help="model zip (default: the latest run's final model)")
    diagnose.add_argument("--exp-id", type=int, default=0, help="run number <env>_<n> (default 0: the latest)")
    diagnose.add_argument("--load-best", action="store_true", help="the run's best model")
    diagnose.add_argument("--load-checkpoint", type=int, default=None, help="the run's checkpoint at N steps")
    diagnose.add_argument("-n", "--n-episodes", type=int, default=20, help="episodes (default: 20)")
    diagnose.add_argument("--stochastic", action="store_true", help="the exploring policy instead of the mean")
    return parser


# ---------------------------------------------------------------------------------------------- shared steps
def _prepare(args: argparse.Namespace) -> None:
    """One torch thread, the envs registered, the env id checked."""
    import importlib

    import gymnasium as gym
    import torch as th

    import sb3_hits_envs

    th.set_num_threads(max(1, args.num_threads))
    for module in args.gym_packages:
        try:
            importlib.import_module(module)
        except ImportError as error:
            raise CliError(f"Cannot import --gym-packages module {module!r}: {error}") from error
    if args.env not in gym.registry:
        from sb3_hits.zoo.hyperparams import closest

        raise CliError(
            f"Unknown environment {args.env!r}{closest(args.env, gym.registry)}. The project's environments: "
            f"{', '.join(sb3_hits_envs.ENV_IDS)}; others must be registered by a module given with --gym-packages."
        )


def _conf_file(args: argparse.Namespace) -> str:
    path = pathlib.Path(args.conf_file) if args.conf_file else HYPERPARAMS_DIR / f"{args.algo}.yml"
    if not path.is_file():
        hint = "" if args.conf_file else " (the default, from rl_zoo_hyperparams/): reinstall or pass --conf-file"
        raise CliError(f"Hyperparameter file {path} not found{hint}.")
    return str(path)


def _zoo_namespace(args: argparse.Namespace) -> argparse.Namespace:
    """The command line as rl-zoo saves it with a run (``args.yml``; rl-zoo's enjoy reads ``env_kwargs``)."""
    saved = argparse.Namespace(**vars(args))
    saved.env_kwargs = parse_key_values(args.env_kwargs)
    saved.hyperparams = parse_key_values(args.hyperparams)
    return saved


def _manager_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """rl-zoo ExperimentManager arguments shared by ``train`` and ``tune``."""
    return {
        "hyperparams": parse_key_values(args.hyperparams),
        "env_kwargs": parse_key_values(args.env_kwargs),
        "seed": args.seed,
        "verbose": args.verbose,
        "device": args.device,
        "config": _conf_file(args),
        "show_progress": args.progress,
        "log_interval": -1,  # the algorithm's default (rl-zoo's constructor default, 0, breaks SB3's SAC)
    }


# ---------------------------------------------------------------------------------------------- commands
def train(args: argparse.Namespace) -> pathlib.Path:
    """Train with rl-zoo's ExperimentManager; return the saved model's path."""
    from sb3_hits.zoo import HierarchyExperimentManager

    if args.trained_agent and not (args.trained_agent.endswith(".zip") and pathlib.Path(args.trained_agent).is_file()):
        raise CliError(f"--trained-agent must be an existing .zip file, got {args.trained_agent!r}.")
    manager = HierarchyExperimentManager(
        _zoo_namespace(args),
        args.algo,
        args.env,
        args.log_folder,
        tensorboard_log=args.tensorboard_log,
        n_timesteps=args.n_timesteps,
        eval_freq=args.eval_freq,
        n_eval_episodes=args.eval_episodes,
        save_freq=args.save_freq,
        trained_agent=args.trained_agent,
        save_replay_buffer=args.save_replay_buffer,
        **_manager_kwargs(args),
    )
    result = manager.setup_experiment()
    assert result is not None
    model, _ = result
    manager.learn(model)
    manager.save_trained_model(model)
    path = pathlib.Path(manager.save_path) / f"{manager.env_name}.zip"
    print(f"Trained {args.algo} on {args.env} for {model.num_timesteps} steps: {path}")
    return path


def tune(args: argparse.Namespace) -> Any:
    """Run (or join) an Optuna study; return it."""
    from sb3_hits.zoo import HierarchyExperimentManager

    if args.n_trials < 0:
        raise CliError(f"--n-trials must be at least 0, got {args.n_trials}.")
    manager = HierarchyExperimentManager(
        _zoo_namespace(args),
        args.algo,
        args.env,
        args.log_folder,
        n_timesteps=args.n_timesteps,
        eval_freq=-1,
        n_eval_episodes=args.eval_episodes,
        optimize_hyperparameters=True,
        storage=args.storage,
        study_name=args.study_name,
        n_trials=args.n_trials,
        max_total_trials=args.max_total_trials,
        n_jobs=args.n_jobs,
        sampler=args.sampler,
        pruner=args.pruner,
        n_startup_trials=args.n_startup_trials,
        n_evaluations=args.n_evaluations,
        n_seeds=args.n_seeds,
        objective_range=tuple(args.objective_range) if args.objective_range else None,
        metric=args.metric,
        tune_budget=tuple(args.tune_budget) if args.tune_budget else None,
        sampler_seed=args.sampler_seed,
        **_manager_kwargs(args),
    )
    if manager.setup_experiment() is not None:
        raise AssertionError("setup_experiment builds no model when tuning")
    return manager.hyperparameters_optimization()


def _model_path(args: argparse.Namespace) -> tuple[pathlib.Path, dict[str, Any]]:
    """The model to run (``--model`` or rl-zoo's run folders) and the env kwargs its run was trained with."""
    import yaml
    from huggingface_sb3 import EnvironmentName
    from rl_zoo3.utils import get_model_path

    if args.model:
        return pathlib.Path(args.model), {}
    try:
        _, model_path, log_path = get_model_path(
            args.exp_id, args.log_folder, args.algo, EnvironmentName(args.env), args.load_best, args.load_checkpoint
        )
    except (AssertionError, ValueError) as error:
        raise CliError(f"No saved {args.algo} model for {args.env} under {args.log_folder}: {error}") from error
    saved_args = pathlib.Path(log_path) / args.env / "args.yml"
    env_kwargs: dict[str, Any] = {}
    if saved_args.is_file():
        env_kwargs = yaml.load(saved_args.read_text(), Loader=yaml.UnsafeLoader).get("env_kwargs") or {}
    return pathlib.Path(model_path), env_kwargs


def enjoy(args: argparse.Namespace) -> list[Any]:
    """Run a saved model; return its episodes."""
    import gymnasium as gym
    import numpy as np

    from sb3_hits.zoo.enjoy import load_model, run_episodes, save_video

    path, env_kwargs = _model_path(args)
    env_kwargs.update(parse_key_values(args.env_kwargs) or {})
    render_mode = "rgb_array" if args.video else "human" if args.render else None
    env = gym.make(args.env, render_mode=render_mode, **env_kwargs)
    model = load_model(args.algo, path, env, device=args.device)
    print(f"Running {path} on {args.env}")
    frames: list[np.ndarray] | None = [] if args.video else None
    episodes = run_episodes(
        model, env, args.n_episodes, deterministic=not args.stochastic, seed=args.seed, frames=frames
    )
    for index, episode in enumerate(episodes, start=1):
        print(
            f"episode {index}: return {episode.episode_return:.1f}, length {episode.length}, "
            f"success {episode.success}, subgoals {episode.subgoals}"
        )
    returns = [episode.episode_return for episode in episodes]
    success_rate = np.mean([episode.success for episode in episodes])
    summary = f"return {np.mean(returns):.1f} ± {np.std(returns):.1f}"
    print(f"{len(episodes)} episodes: success rate {success_rate:.2f}, {summary}")
    if frames is not None:
        fps = int(env.metadata.get("render_fps", 30))
        print(f"Video ({len(frames)} frames): {save_video(frames, args.video, fps)}")
    env.close()
    return episodes


def plot(args: argparse.Namespace) -> pathlib.Path:
    """Plot learning curves; return the PNG's path."""
    from sb3_hits.zoo.plots import plot_learning_curves

    curves = plot_learning_curves(args.log_folder, args.env, args.algo, args.output, args.metric)
    for curve in curves:
        print(
            f"{curve.env_id} {curve.algo}: {len(curve.values)} runs, {len(curve.steps)} evaluations, at "
            f"{int(curve.steps[-1])} steps {curve.mean[-1]:.3f} ± {curve.std[-1]:.3f}"
        )
    print(f"Plot: {args.output}")
    return pathlib.Path(args.output)


def check_env(args: argparse.Namespace) -> Any:
    """Check an env for hierarchical use; print and return the report."""
    import warnings

    from sb3_hits.env_checker import EnvCheckError
    from sb3_hits.env_checker import check_env as check

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the report lists the warnings itself
        try:
            report = check(
                args.env,
                subgoal_budget=args.subgoal_budget,
                delta_t_max=args.delta_t_max,
                n_steps=args.n_steps,
                seed=args.seed,
                warn=False,
            )
        except EnvCheckError as error:
            raise CliError(f"{error}") from error
    print(report)
    return report


def diagnose(args: argparse.Namespace) -> Any:
    """Diagnose a saved HiTS model on its env; print and return the diagnosis."""
    import gymnasium as gym

    from sb3_hits.diagnostics import diagnose as measure
    from sb3_hits.diagnostics import format_diagnosis
    from sb3_hits.hits import HiTS
    from sb3_hits.zoo.enjoy import load_model, saved_algo

    path, env_kwargs = _model_path(args)
    saved = saved_algo(pathlib.Path(path))
    if saved not in (None, "hits"):
        raise CliError(
            f"{path} holds a {saved} model: diagnose measures HiTS models (timed subgoals). Watch it with "
            f"`sb3-hits enjoy --algo {saved} --env {args.env} --model {path}`."
        )
    env_kwargs.update(parse_key_values(args.env_kwargs) or {})
    env = gym.make(args.env, **env_kwargs)
    model = load_model("hits", path, env, device=args.device)
    assert isinstance(model, HiTS), "load_model('hits', ...) loads HiTS models"
    diagnosis = measure(model, env, args.n_episodes, deterministic=not args.stochastic, seed=args.seed)
    policy = "exploring" if args.stochastic else "deterministic"
    print(f"{path} on {args.env}, {args.n_episodes} episodes of the {policy} policy:\n")
    print(format_diagnosis(diagnosis))
    env.close()
    return diagnosis


COMMANDS = {"train": train, "enjoy": enjoy, "tune": tune, "plot": plot, "check-env": check_env, "diagnose": diagnose}


def main(argv: Sequence[str] | None = None) -> int:
    """
    Entry point of ``sb3-hits`` and ``python -m sb3_hits``.

    :param argv: arguments (default: the command line)
    :return: exit status
    """
    args = build_parser().parse_args(argv)
    try:
        if args.command != "plot":
            _prepare(args)
        COMMANDS[args.command](args)
    except (CliError, ImportError, ValueError, TypeError) as error:
        # ZooError (a ValueError) is only defined once sb3_hits.zoo, which needs rl_zoo3, was imported.
        hyperparams = sys.modules.get("sb3_hits.zoo.hyperparams")
        zoo_error = hyperparams is not None and isinstance(error, hyperparams.ZooError)
        missing_extra = isinstance(error, ImportError) and "sb3_hits.zoo needs" in str(error)
        # Arguments of the wrong type (``-params subgoal_budget:abc``), refused by sb3_hits.checks at the door.
        checks = sys.modules.get("sb3_hits.checks")
        bad_argument = checks is not None and isinstance(error, checks.ArgumentTypeError)
        if not (isinstance(error, CliError) or zoo_error or missing_extra or bad_argument):
            raise
        print(f"sb3-hits: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
