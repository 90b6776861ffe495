"""rl-zoo's ExperimentManager for HiTS, HAC and SAC+HER: checked entries, budget-aware evaluation, seeded tuning."""

from __future__ import annotations

import copy
import os
import socket
import sys
import time
import warnings
from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np
import optuna
import yaml
from optuna.samplers import BaseSampler, RandomSampler, TPESampler
from optuna.study import MaxTrialsCallback
from optuna.trial import TrialState
from rl_zoo3.callbacks import SaveVecNormalizeCallback
from rl_zoo3.exp_manager import ExperimentManager
from rl_zoo3.utils import ALGOS
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.vec_env import VecEnv

from sb3_hits.common import HierarchicalAlgorithm
from sb3_hits.zoo.evaluation import HierarchyEvalCallback, default_metric, evaluate_model, failure_return
from sb3_hits.zoo.hyperparams import (
    HIERARCHICAL_ALGOS,
    PROJECT_ALGOS,
    ZooError,
    cap_buffer_sizes,
    n_levels_of,
    prepare_hyperparams,
    read_entry,
    resolve_classes,
)
from sb3_hits.zoo.samplers import PROJECT_SAMPLERS, convert_level_params
from sb3_hits.zoo.storage import load_existing_study, open_storage

METRICS = ("success", "return")


class HierarchyExperimentManager(ExperimentManager):
    """
    rl-zoo's experiment manager with what the project's algorithms need; other algorithms behave as in rl-zoo.

    * entries are checked and per-level keys moved into the levels
      (:func:`~sb3_hits.zoo.hyperparams.prepare_hyperparams`);
    * hierarchies are evaluated with episodes ending at the subgoal budget (:class:`HierarchyEvalCallback`);
    * tuning trains ``n_seeds`` seeds per trial side by side, reports their mean metric after every evaluation
      (for pruning) and returns its mean over ``objective_range``; studies live in any Optuna storage.

    Positional and keyword arguments are rl-zoo's (see ``rl_zoo3.train``); the keyword-only ones are added.

    :param n_seeds: seeds per trial (seeds ``seed, seed + 1, ...``; every trial sees the same seeds)
    :param objective_range: ``(first, last)`` env steps whose evaluations the objective averages
        (default: the second half of the run)
    :param metric: ``"success"`` or ``"return"`` (default: the env's objective, see ``default_metric``)
    :param tune_budget: ``(min, max)`` to tune the subgoal budget, ``None`` to keep the entry's
    :param sampler_seed: seed of the Optuna sampler (``None``: random, so that workers explore differently)
    """

    def __init__(
        self,
        *args: Any,
        n_seeds: int = 1,
        objective_range: tuple[int, int] | None = None,
        metric: str | None = None,
        tune_budget: tuple[int, int] | None = None,
        sampler_seed: int | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(*args, **kwargs)
        if n_seeds < 1:
            raise ZooError(f"--n-seeds must be at least 1, got {n_seeds}.")
        if metric is not None and metric not in METRICS:
            raise ZooError(f"Unknown metric {metric!r}: use one of {', '.join(METRICS)}.")
        self.n_seeds = n_seeds
        self.objective_range = objective_range
        self.metric = metric or default_metric(self.env_name.gym_id)
        self.tune_budget = tune_budget
        self.sampler_seed = sampler_seed
        self._entry: dict[str, Any] = {}
        self._sampler_extra: dict[str, Any] | None = None

    @property
    def project_algo(self) -> bool:
        """Whether the algorithm is one of the project's (HiTS, HAC, SAC+HER)."""
        return self.algo in PROJECT_ALGOS

    # ------------------------------------------------------------------ hyperparameters
    def read_hyperparameters(self) -> tuple[dict[str, Any], dict[str, Any]]:
        if not self.project_algo:
            return super().read_hyperparameters()
        source = self.config
        if self.config.endswith((".yml", ".yaml")):
            # The file alone first: a mistake is then reported where it is, before rl-zoo's own errors.
            prepare_hyperparams(self.algo, read_entry(self.config, self.env_name.gym_id), source=self.config)
            source = "the -params overrides" if self.custom_hyperparams else self.config
        hyperparams, _ = super().read_hyperparameters()
        prepared = prepare_hyperparams(self.algo, hyperparams, source=source)
        self._entry = copy.deepcopy(prepared)
        saved = OrderedDict((key, prepared[key]) for key in sorted(prepared))
        return resolve_classes(self.algo, prepared), saved

    # ------------------------------------------------------------------ folders and callbacks
    def create_log_folder(self) -> None:
        # A tuning worker writes no run: an empty run folder would become the "latest run" of `enjoy`.
        if not self.optimize_hyperparameters:
            super().create_log_folder()

    def create_envs(self, n_envs: int, eval_env: bool = False, no_log: bool = False) -> VecEnv:
        return super().create_envs(n_envs, eval_env=eval_env, no_log=no_log or self.optimize_hyperparameters)

    def create_callbacks(self) -> None:
        if self.algo not in HIERARCHICAL_ALGOS:
            super().create_callbacks()
            return
        # rl-zoo adds the progress bar and checkpoints; the evaluation must end episodes at the budget.
        eval_freq, self.eval_freq = self.eval_freq, -1
        super().create_callbacks()
        self.eval_freq = eval_freq
        if self.eval_freq > 0 and not self.optimize_hyperparameters:
            self.eval_freq = max(self.eval_freq // self.n_envs, 1)
            self.callbacks.append(
                HierarchyEvalCallback(
                    self.create_envs(self.n_eval_envs, eval_env=True),
                    callback_on_new_best=SaveVecNormalizeCallback(save_freq=1, save_path=self.params_path),
                    best_model_save_path=self.save_path,
                    n_eval_episodes=self.n_eval_episodes,
                    log_path=self.save_path,
                    eval_freq=self.eval_freq,
                    deterministic=self.deterministic_eval,
                    verbose=self.verbose,
                    failure_return=failure_return(self.env_name.gym_id),
                )
            )

    # ------------------------------------------------------------------ tuning
    def _create_sampler(self, sampler_method: str) -> BaseSampler:
        # Grouped multivariate TPE copes with the conditional entropy parameters (fixed value or target).
        if sampler_method == "tpe":
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                return TPESampler(
                    n_startup_trials=self.n_startup_trials, seed=self.sampler_seed, multivariate=True, group=True
                )
        if sampler_method == "random":
            return RandomSampler(seed=self.sampler_seed)
        return super()._create_sampler(sampler_method)

    def evaluation_steps(self) -> list[int]:
        """Env steps after which a trial is evaluated (``n_evaluations`` evenly spaced ones)."""
        n_evaluations = max(1, int(self.n_evaluations or 1))
        steps = np.linspace(self.n_timesteps / n_evaluations, self.n_timesteps, n_evaluations)
        return sorted({round(float(step)) for step in steps})

    def objective_steps(self) -> list[int]:
        """The evaluation steps inside the objective's step range."""
        first, last = self.objective_range or (self.n_timesteps // 2 + 1, self.n_timesteps)
        steps = [step for step in self.evaluation_steps() if first <= step <= last]
        if not steps:
            raise ZooError(
                f"No evaluation falls in the objective range [{first}, {last}] (evaluations at "
                f"{self.evaluation_steps()}): widen --objective-range or raise --n-evaluations."
            )
        return steps

    def _trial_model(self, hyperparams: dict[str, Any], seed: int) -> BaseAlgorithm:
        env = self.create_envs(self.n_envs, no_log=True)
        return ALGOS[self.algo](
            env=env,
            tensorboard_log=None,
            seed=seed,
            verbose=max(self.verbose - 1, 0),
            device=self.device,
            **hyperparams,
        )

    def sampler_args(self) -> dict[str, Any]:
        """What the project's samplers need beyond rl-zoo's arguments, e.g. each level's action size."""
        if self._sampler_extra is None:
            extra: dict[str, Any] = {
                "tune_budget": self.tune_budget,
                "n_levels": n_levels_of(self.algo, self._entry),
                "high_reward": self._entry.get("high_reward", "goal"),
            }
            if self.algo in HIERARCHICAL_ALGOS:
                # A probe model tells the levels' action sizes (HiTS's higher level: subgoal + Δt).
                probe = self._trial_model(cap_buffer_sizes(self.algo, copy.deepcopy(self._hyperparams), 100), seed=0)
                assert isinstance(probe, HierarchicalAlgorithm)
                extra["level_action_dims"] = [get_action_dim(level.action_space) for level in probe.levels]
                assert probe.env is not None
                probe.env.close()
            self._sampler_extra = extra
        return self._sampler_extra

    def objective(self, trial: optuna.Trial) -> float:
        if not self.project_algo:
            return super().objective(trial)
        sampled = PROJECT_SAMPLERS[self.algo](trial, self.n_actions, self.n_envs, self.sampler_args())
        hyperparams = prepare_hyperparams(self.algo, {**copy.deepcopy(self._hyperparams), **sampled}, "the trial")
        hyperparams = cap_buffer_sizes(self.algo, resolve_classes(self.algo, hyperparams), self.n_timesteps)
        seeds = [self.seed + offset for offset in range(self.n_seeds)]
        in_range = set(self.objective_steps())
        eval_env = self.create_envs(self.n_eval_envs, eval_env=True)
        models: list[BaseAlgorithm] = []
        curve: list[tuple[int, float]] = []
        start = time.time()
        try:
            # Inside the try: sampled values can be invalid together (a budget too large for delta_t_min).
            models += [self._trial_model(hyperparams, seed) for seed in seeds]
            for index, step in enumerate(self.evaluation_steps(), start=1):
                # Seeds advance together so that a trial is pruned on its mean over seeds.
                values = [self._train_and_evaluate(model, step, eval_env) for model in models]
                curve.append((step, float(np.mean(values))))
                trial.report(curve[-1][1], index)
                if trial.should_prune():
                    raise optuna.TrialPruned()
        except (AssertionError, ValueError) as error:
            # As in rl-zoo: sampled values that make training diverge (NaN) prune the trial.
            print(f"Trial {trial.number} failed ({error}); pruned. Sampled: {sampled}")
            raise optuna.TrialPruned() from error
        finally:
            trial.set_user_attr("curve", curve)
            trial.set_user_attr("seeds", seeds)
            trial.set_user_attr("worker", f"{socket.gethostname()}:{os.getpid()}")
            trial.set_user_attr("minutes", round((time.time() - start) / 60, 2))
            for model in models:
                assert model.env is not None
                model.env.close()
            eval_env.close()
        return float(np.mean([score for step, score in curve if step in in_range]))

    def _train_and_evaluate(self, model: BaseAlgorithm, step: int, eval_env: VecEnv) -> float:
        if step > model.num_timesteps:
            model.learn(step - model.num_timesteps, reset_num_timesteps=False)
        result = evaluate_model(
            model,
            eval_env,
            self.n_eval_episodes,
            self.deterministic_eval,
            failure_return=failure_return(self.env_name.gym_id),
        )
        return result["success_rate"] if self.metric == "success" else result["mean_return"]

    def default_storage(self) -> str:
        """The SQLite file used when no storage is given: ``<log folder>/<algo>/<env>_optuna.db``."""
        path = Path(self.log_folder) / self.algo / f"{self.env_name}_optuna.db"
        path.parent.mkdir(parents=True, exist_ok=True)
        return str(path)

    def hyperparameters_optimization(self) -> optuna.Study:  # type: ignore[override]
        """
        Run ``n_trials`` trials (0: only report) of the study, then print the best trial and write its
        hyperparameters as an rl-zoo entry next to the study's other results.

        :return: the study
        """
        if self.n_trials > 0:
            self.objective_steps()  # a step range without evaluations fails here, before any trial
        storage_name = self.storage or self.default_storage()
        study = self._open_study(storage_name)
        if self.n_trials > 0:
            if self.verbose > 0:
                print(
                    f"Study {study.study_name!r} in {storage_name}: {self.n_trials} trial(s) x {self.n_seeds} "
                    f"seed(s) x {self.n_timesteps} steps, {self.metric} averaged over steps {self.objective_steps()}"
                )
            callbacks = []
            if self.max_total_trials is not None:
                counted = (TrialState.COMPLETE, TrialState.RUNNING, TrialState.PRUNED)
                callbacks.append(MaxTrialsCallback(self.max_total_trials, states=counted))
            study.optimize(
                self.objective,
                n_trials=self.n_trials,
                n_jobs=self.n_jobs,
                callbacks=callbacks,
                gc_after_trial=True,
                show_progress_bar=self.show_progress,
            )
        self.report(study, storage_name)
        return study

    def _open_study(self, storage_name: str) -> optuna.Study:
        """The study to work on: created by the first worker, joined by the others; it must exist to report."""
        storage = open_storage(storage_name, must_exist=self.n_trials == 0)
        study_name = self.study_name or f"{self.algo}-{self.env_name}"
        if self.n_trials == 0:
            return load_existing_study(storage, study_name, storage_name)
        study = optuna.create_study(
            storage=storage,
            study_name=study_name,
            sampler=self._create_sampler(self.sampler),
            pruner=self._create_pruner(self.pruner),
            direction="maximize",
            load_if_exists=True,
        )
        if "command" not in study.user_attrs:
            study.set_user_attr("command", " ".join(sys.orig_argv))
        return study

    def best_entry(self, study: optuna.Study) -> dict[str, Any]:
        """The study's best hyperparameters as an rl-zoo entry (the tuned entry with the best trial's values)."""
        best = prepare_hyperparams(self.algo, {**self._entry, **convert_level_params(study.best_trial.params)})
        return {key: best[key] for key in sorted(best)}

    def report(self, study: optuna.Study, storage_name: str) -> Path | None:
        """
        Print the study's trials and best parameters; write the best entry to
        ``<log folder>/<algo>/best_<study>.yml``.

        :param study: the study
        :param storage_name: the storage, for the printout
        :return: the yaml file, or ``None`` when no trial completed
        """
        counts = {state.name.lower(): len(study.get_trials(states=(state,))) for state in TrialState}
        print(f"Study {study.study_name!r} ({storage_name}): {sum(counts.values())} trials ({counts_text(counts)})")
        if counts["complete"] == 0:
            print("No trial has completed yet.")
            return None
        best = study.best_trial
        print(f"Best trial: #{best.number}, {self.metric} {best.value:.4f}")
        for key, value in best.params.items():
            print(f"    {key}: {value}")
        path = Path(self.log_folder) / self.algo / f"best_{study.study_name}.yml"
        path.parent.mkdir(parents=True, exist_ok=True)
        if self.project_algo and self._entry:
            entry = {self.env_name.gym_id: self.best_entry(study)}
            path.write_text(
                f"# Best of study {study.study_name!r} (trial #{best.number}, {self.metric} {best.value:.4f})\n"
                + yaml.dump(entry, sort_keys=False)
            )
            print(f"Best hyperparameters written to {path}")
            return path
        return None


def counts_text(counts: dict[str, int]) -> str:
    """``"3 complete, 1 pruned"`` from counts per trial state (states without trials left out)."""
    return ", ".join(f"{count} {state}" for state, count in counts.items() if count) or "none"
