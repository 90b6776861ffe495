"""
Optuna samplers of the search the paper ran (SPEC §5): per level the learning rate, τ and the entropy
coefficient (fixed value or SAC's automatic tuning with a target entropy), HiTS's Δt cost w (its subgoal cost c
where the higher level is rewarded with the env's return), optionally the subgoal budget.

They follow rl-zoo's convention: ``sample_*(trial, n_actions, n_envs, additional_args)`` suggests raw values
and returns them converted to hyperparameters by :func:`convert_level_params`, which also turns a finished
trial's ``params`` back into hyperparameters. Level keys come out as ``low.learning_rate`` / ``high.tau`` (see
:mod:`sb3_hits.zoo.hyperparams`). ``additional_args`` may give ``level_action_dims`` (the action size of each
level, for the range of the target entropy), ``n_levels`` (HAC), ``tune_budget`` (``(min, max)`` or ``None``) and
``high_reward`` (HiTS's reward form of the higher level, ``"goal"`` when not given).
"""

from __future__ import annotations

from typing import Any

import optuna

# Suffixes of per-level parameters, and parameters of the whole hierarchy.
LEVEL_PARAMS = ("learning_rate", "tau", "ent_mode", "ent_coef", "target_entropy")
HIERARCHY_PARAMS = ("delta_t_cost", "subgoal_cost", "subgoal_budget")
# Range of HiTS's cost per subgoal, w of the "goal" form and c of the "return" form (log-uniform).
COST_RANGE = (1e-2, 10.0)


def sample_level(trial: optuna.Trial, prefix: str, action_dim: int) -> None:
    """
    Suggest one level's learning rate, τ and entropy setting (ranges cover the tuned values of SPEC §5).

    :param trial: the trial
    :param prefix: the level's name (``low``, ``high``, ``level_1``) or ``""`` for a single learner
    :param action_dim: the level's action size (the target entropy lies in ``[-3·dim, 0]``: Pendulum's tuned
        lower level has -2.6 for one action)
    """
    name = f"{prefix}_" if prefix else ""
    trial.suggest_float(f"{name}learning_rate", 1e-5, 1e-2, log=True)
    trial.suggest_float(f"{name}tau", 5e-5, 0.5, log=True)
    if trial.suggest_categorical(f"{name}ent_mode", ["fixed", "auto"]) == "fixed":
        trial.suggest_float(f"{name}ent_coef", 1e-4, 10.0, log=True)
    else:
        trial.suggest_float(f"{name}target_entropy", -3.0 * action_dim, 0.0)


def _level_prefixes(n_levels: int) -> list[str]:
    return ["low", *(f"level_{level}" for level in range(1, n_levels - 1)), "high"]


def _sample_hierarchy(trial: optuna.Trial, n_actions: int, additional_args: dict[str, Any], n_levels: int) -> None:
    dims = additional_args.get("level_action_dims") or [n_actions] * n_levels
    for prefix, dim in zip(_level_prefixes(n_levels), dims):
        sample_level(trial, prefix, int(dim))
    budget = additional_args.get("tune_budget")
    if budget is not None:
        trial.suggest_int("subgoal_budget", int(budget[0]), int(budget[1]))


def sample_hits_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """
    HiTS: both levels and the cost in the higher level's reward: w, the Δt cost of the ``"goal"`` form, or c, the
    cost per subgoal of the ``"return"`` form (paper Eq. 4; the ``"goal"`` form's w is unused there).

    :param trial: the trial
    :param n_actions: the env's action size
    :param n_envs: number of envs (unused)
    :param additional_args: see the module docstring
    :return: hyperparameters with level keys (``low.tau``, ...)
    """
    _sample_hierarchy(trial, n_actions, additional_args, n_levels=2)
    cost = "subgoal_cost" if additional_args.get("high_reward") == "return" else "delta_t_cost"
    trial.suggest_float(cost, *COST_RANGE, log=True)
    return convert_level_params(trial.params)


def sample_hac_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """
    HAC: every level (``additional_args["n_levels"]``, default 2).

    :param trial: the trial
    :param n_actions: the env's action size
    :param n_envs: number of envs (unused)
    :param additional_args: see the module docstring
    :return: hyperparameters with level keys
    """
    _sample_hierarchy(trial, n_actions, additional_args, n_levels=int(additional_args.get("n_levels", 2)))
    return convert_level_params(trial.params)


def sample_sac_her_params(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
    """
    SAC+HER: the same search for its single learner.

    :param trial: the trial
    :param n_actions: the env's action size
    :param n_envs: number of envs (unused)
    :param additional_args: unused
    :return: SAC hyperparameters
    """
    sample_level(trial, "", n_actions)
    return convert_level_params(trial.params)


def convert_level_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """
    Hyperparameters from sampled values: ``high_ent_mode: auto`` with ``high_target_entropy: -9`` becomes
    ``high.ent_coef: "auto"`` and ``high.target_entropy: -9``; hierarchy parameters stay as they are.

    :param sampled_params: a trial's ``params``
    :return: hyperparameters (level keys dotted)
    """
    hyperparams: dict[str, Any] = {}
    for name, value in sampled_params.items():
        if name in HIERARCHY_PARAMS:
            hyperparams[name] = value
            continue
        suffix = next((suffix for suffix in LEVEL_PARAMS if name == suffix or name.endswith(f"_{suffix}")), None)
        if suffix is None:
            raise ValueError(f"Unknown sampled parameter {name!r}.")
        prefix = name[: -len(suffix)].rstrip("_")
        key = f"{prefix}.{suffix}" if prefix else suffix
        if suffix == "ent_mode":
            if value == "auto":
                hyperparams[key.replace("ent_mode", "ent_coef")] = "auto"
            continue
        hyperparams[key] = value
    return hyperparams


PROJECT_SAMPLERS = {"hits": sample_hits_params, "hac": sample_hac_params, "sac": sample_sac_her_params}
