"""
Hyperparameter entries of rl-zoo files for HiTS, HAC and SAC+HER: per-level keys, overrides and validation.

An entry of ``hits.yml`` passes its keys to :class:`~sb3_hits.HiTS` as rl-zoo does for any algorithm; the
levels' learner arguments live in ``learner_kwargs`` (both levels), ``low_kwargs`` and ``high_kwargs`` (HAC:
``level_kwargs``, a list, lowest level first). On top of rl-zoo, overrides and sampled values may name a level:
``high.learning_rate`` (or ``low.``, ``level_<i>.``); a learner key without a level, e.g. ``learning_rate``, is
set at every level.
"""

from __future__ import annotations

import copy
import difflib
import inspect
import pathlib
from collections.abc import Iterable
from typing import Any

import yaml
from stable_baselines3 import SAC
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_hits.common import HIERARCHY_LEVEL_KEYS, ROLLOUT_LOOP_KEYS, learner_class_named
from sb3_hits.hac import HAC
from sb3_hits.hits import HiTS

HIERARCHICAL_ALGOS: dict[str, type[BaseAlgorithm]] = {"hits": HiTS, "hac": HAC}
PROJECT_ALGOS: dict[str, type[BaseAlgorithm]] = {**HIERARCHICAL_ALGOS, "sac": SAC}

# Keys of an entry that rl-zoo's ExperimentManager consumes itself (never passed to the algorithm).
ZOO_KEYS = frozenset(
    {
        "n_timesteps",
        "policy",
        "n_envs",
        "normalize",
        "env_wrapper",
        "vec_env_wrapper",
        "callback",
        "frame_stack",
        "monitor_kwargs",
        "env_kwargs",
        "noise_type",
        "noise_std",
    }
)
# Arguments that rl-zoo passes from the command line: an entry that sets them would clash.
COMMAND_LINE_KEYS = {
    "env": "--env",
    "seed": "--seed",
    "verbose": "--verbose",
    "device": "--device",
    "tensorboard_log": "--tensorboard-log",
}
# Arguments of a level's learner that its hierarchy sets (the level's buffer, spaces and bookkeeping).
_SET_BY_HIERARCHY = frozenset(
    {"self", "policy", "env", "replay_buffer_class", "replay_buffer_kwargs", "seed", "device", "verbose"}
    | {"tensorboard_log", "_init_setup_model"}
    | set(ROLLOUT_LOOP_KEYS)
)


class ZooError(ValueError):
    """A mistake in a command line or a hyperparameter file, reported without a traceback."""


def closest(name: str, candidates: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest candidate, or an empty string."""
    matches = difflib.get_close_matches(name, list(candidates), n=1)
    return f" (did you mean {matches[0]!r}?)" if matches else ""


def constructor_keys(cls: type) -> set[str]:
    """Keyword arguments of a class's constructor (without SB3's private ``_init_setup_model``)."""
    return set(inspect.signature(cls).parameters) - {"args", "kwargs", "_init_setup_model"}


def level_keys(cls: type) -> set[str]:
    """Keys a level of a hierarchy accepts: its learner's arguments and the hierarchy's per-level keys."""
    return (constructor_keys(cls) - _SET_BY_HIERARCHY) | set(HIERARCHY_LEVEL_KEYS)


def read_entries(path: str | pathlib.Path) -> dict[str, Any]:
    """
    The entries of an rl-zoo yaml file, with clear errors for a missing or malformed file.

    :param path: the yaml file
    :return: ``{env_id: entry}``
    """
    path = pathlib.Path(path)
    if not path.is_file():
        raise ZooError(f"Hyperparameter file {path} does not exist.")
    try:
        entries = yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        raise ZooError(f"{path} is not valid yaml: {error}") from error
    if not isinstance(entries, dict) or not all(isinstance(entry, dict) for entry in entries.values()):
        raise ZooError(f"{path} must map env ids to dicts of hyperparameters.")
    return entries


def read_entry(path: str | pathlib.Path, env_id: str) -> dict[str, Any]:
    """
    One env's entry (or the file's ``default`` entry).

    :param path: the yaml file
    :param env_id: the env id
    :return: a copy of the entry
    """
    entries = read_entries(path)
    if env_id in entries:
        return copy.deepcopy(entries[env_id])
    if "default" in entries:
        return copy.deepcopy(entries["default"])
    raise ZooError(
        f"{path} has no entry for {env_id}{closest(env_id, entries)}. Its entries: {', '.join(sorted(entries))}."
    )


def resolve_class(name: str | type) -> type:
    """
    A learner class from its rl-zoo name (``"sac"``, ``"tqc"``, ...) or a dotted path (``"sb3_contrib.TQC"``).

    :param name: name or class
    :return: the class
    """
    if not isinstance(name, str):
        return name
    from rl_zoo3.utils import ALGOS, get_class_by_name

    if name.lower() in ALGOS:
        return ALGOS[name.lower()]
    if "." in name:
        try:
            return get_class_by_name(name)
        except (ImportError, AttributeError) as error:
            raise ZooError(f"Cannot import the learner class {name!r}: {error}") from error
    raise ZooError(f"Unknown learner class {name!r}: use one of {', '.join(sorted(ALGOS))} or a dotted path.")


def n_levels_of(algo: str, hyperparams: dict[str, Any]) -> int:
    """Number of levels of an entry (HiTS: 2; HAC: ``n_levels``, default 2; SAC: 1)."""
    if algo == "hac":
        return int(hyperparams.get("n_levels", 2))
    return 2 if algo == "hits" else 1


def level_names(algo: str, n_levels: int) -> dict[str, int]:
    """Prefixes that name a level in an override: ``low``, ``high`` and ``level_<i>``."""
    names = {f"level_{level}": level for level in range(n_levels)}
    names.update(low=0, high=n_levels - 1)
    return names


def level_classes_of(algo: str, hyperparams: dict[str, Any]) -> list[type]:
    """The learner class of each level (lowest first): the entry's classes, else the one its ``learner`` names."""
    try:
        default = learner_class_named(hyperparams.get("learner", "torch"))
    except (ImportError, ValueError) as error:
        raise ZooError(str(error)) from error
    if algo == "hits":
        low, high = hyperparams.get("low_class") or default, hyperparams.get("high_class") or default
        return [resolve_class(low), resolve_class(high)]
    classes = hyperparams.get("level_classes") or [None] * n_levels_of(algo, hyperparams)
    return [resolve_class(cls or default) for cls in classes]


def _level_dicts(algo: str, hyperparams: dict[str, Any], n_levels: int) -> list[dict[str, Any]]:
    """The per-level dicts inside ``hyperparams`` (created if missing), lowest level first."""
    if algo == "hits":
        for key in ("low_kwargs", "high_kwargs"):
            hyperparams[key] = dict(hyperparams.get(key) or {})
        return [hyperparams["low_kwargs"], hyperparams["high_kwargs"]]
    levels = [dict(level or {}) for level in (hyperparams.get("level_kwargs") or [])]
    if len(levels) > n_levels:
        raise ZooError(f"level_kwargs has {len(levels)} entries but the hierarchy has n_levels={n_levels}.")
    levels += [{} for _ in range(n_levels - len(levels))]
    hyperparams["level_kwargs"] = levels
    return levels


def _evaluate_dict_string(value: Any) -> Any:
    """rl-zoo writes nested arguments as strings such as ``"dict(net_arch=[64, 64])"``."""
    if isinstance(value, str) and value.startswith("dict("):
        return eval(value, {"dict": dict})
    return value


def prepare_hyperparams(algo: str, hyperparams: dict[str, Any], source: str = "the hyperparameters") -> dict[str, Any]:
    """
    Check an entry (with overrides applied) and move level keys into the levels' dicts.

    :param algo: ``hits``, ``hac`` or ``sac``
    :param hyperparams: the entry, possibly with ``level.key`` or bare learner keys from overrides
    :param source: where the entry came from, for error messages
    :return: a new dict that the algorithm accepts (after rl-zoo removed its own keys)
    """
    if algo not in PROJECT_ALGOS:
        return dict(hyperparams)
    result = copy.deepcopy(hyperparams)
    algo_keys = constructor_keys(PROJECT_ALGOS[algo])
    for key, flag in COMMAND_LINE_KEYS.items():
        if key in result:
            raise ZooError(f"{key!r} in {source}: it is set on the command line ({flag}).")
    if algo == "sac":
        _check_keys(result, algo_keys | ZOO_KEYS, f"{algo} in {source}")
        return result
    n_levels = n_levels_of(algo, result)
    levels = _level_dicts(algo, result, n_levels)
    classes = level_classes_of(algo, result)
    shared_keys = set().union(*(level_keys(cls) for cls in classes))
    names = level_names(algo, n_levels)
    for key in list(result):
        if "." in key:
            prefix, name = key.split(".", 1)
            if prefix not in names:
                raise ZooError(
                    f"Unknown level {prefix!r} in {key!r} ({source}){closest(prefix, names)}: use one of "
                    f"{', '.join(names)}."
                )
            levels[names[prefix]][name] = result.pop(key)
        elif key not in algo_keys and key not in ZOO_KEYS and key in shared_keys:
            value = result.pop(key)
            for level in levels:
                level[key] = copy.deepcopy(value)
    _check_keys(result, algo_keys | ZOO_KEYS, f"{algo} in {source}", also_suggest=shared_keys)
    if result.get("learner_kwargs"):
        result["learner_kwargs"] = dict(result["learner_kwargs"])
        _check_level(result["learner_kwargs"], shared_keys, f"learner_kwargs of {algo} in {source}")
    level_label = {index: name for name, index in names.items() if not name.startswith("level_")}
    for index, (level, cls) in enumerate(zip(levels, classes)):
        label = level_label.get(index, f"level_{index}")
        _check_level(level, level_keys(cls), f"level {label} ({cls.__name__}) of {algo} in {source}")
    return result


def _check_level(level: dict[str, Any], accepted: set[str], where: str) -> None:
    _check_keys(level, accepted, where)
    if "policy_kwargs" in level:
        level["policy_kwargs"] = _evaluate_dict_string(level["policy_kwargs"])


def _check_keys(hyperparams: dict[str, Any], accepted: set[str], where: str, also_suggest: Iterable[str] = ()) -> None:
    """
    Raise a :class:`ZooError` naming the first unknown key, its closest valid key and all valid keys.

    :param hyperparams: the keys to check
    :param accepted: the valid keys
    :param where: what is checked, for the message
    :param also_suggest: further keys that may be what was meant (levels' keys, valid without a level too)
    """
    for key in hyperparams:
        if key not in accepted:
            valid = sorted(accepted - {"policy"} - set(COMMAND_LINE_KEYS))
            level_text = ""
            if also_suggest:
                level_text = f" Learner keys, for every level or one (high.tau): {', '.join(sorted(also_suggest))}."
            raise ZooError(
                f"Unknown hyperparameter {key!r} for {where}{closest(key, [*valid, *also_suggest])}. "
                f"Valid: {', '.join(valid)}.{level_text}"
            )


def resolve_classes(algo: str, hyperparams: dict[str, Any]) -> dict[str, Any]:
    """Replace learner class names (``high_class: tqc``) by classes, in place; return the dict."""
    if algo == "hits":
        for key in ("low_class", "high_class"):
            if isinstance(hyperparams.get(key), str):
                hyperparams[key] = resolve_class(hyperparams[key])
    elif algo == "hac" and hyperparams.get("level_classes"):
        hyperparams["level_classes"] = [resolve_class(cls) for cls in hyperparams["level_classes"]]
    return hyperparams


def cap_buffer_sizes(algo: str, hyperparams: dict[str, Any], n_timesteps: int) -> dict[str, Any]:
    """
    Shrink replay buffers to ``n_timesteps`` (a run never stores more transitions than env steps), in place:
    short tuning runs then keep several seeds' buffers in memory cheaply.

    :param algo: ``hits``, ``hac`` or ``sac``
    :param hyperparams: prepared hyperparameters
    :param n_timesteps: env steps of a run
    :return: the dict
    """
    from sb3_hits.common import DEFAULT_LEVEL_KWARGS

    default = int(DEFAULT_LEVEL_KWARGS["buffer_size"])
    if algo == "sac":
        hyperparams["buffer_size"] = min(int(hyperparams.get("buffer_size", default)), n_timesteps)
        return hyperparams
    shared = hyperparams.get("learner_kwargs") or {}
    levels = _level_dicts(algo, hyperparams, n_levels_of(algo, hyperparams))
    for level in levels:
        level["buffer_size"] = min(int(level.get("buffer_size", shared.get("buffer_size", default))), n_timesteps)
    return hyperparams
