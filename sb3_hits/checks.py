"""
Checks at the door: bad input stops where it enters, with a message that names it and the fix.

- argument types of the algorithms' constructors (from their annotations) and of the levels' learners;
- rewards of the env's ``compute_reward`` on a batch, non-finite observations and rewards of env steps;
- what a saved model or a replay-buffers file holds against what loads it;
- env ids given to ``load``, single envs for :func:`~sb3_hits.evaluation.evaluate_hierarchy`.
"""

from __future__ import annotations

import contextlib
import functools
import inspect
import io
import json
import pathlib
import zipfile
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.base_class import maybe_make_env
from stable_baselines3.common.vec_env import VecEnv

Function = TypeVar("Function", bound=Callable[..., Any])

# The simple types an annotation may combine for its argument to be checked here (others are left to the code).
_CHECKED_TYPES = {"int", "float", "bool", "str", "None", "list[int]", "dict[str, Any]"}
_TYPE_WORDS = {
    "int": "an int",
    "float": "a number",
    "bool": "True or False",
    "str": "a string",
    "None": "None",
    "list[int]": "a list of ints",
    "dict[str, Any]": "a dict of keyword arguments",
}
# Learner arguments (``learner_kwargs``, ``level_kwargs``, ``high_kwargs``, ...) and what they must be.
LEARNER_ARGUMENT_TYPES = {
    "batch_size": "int",
    "buffer_size": "int",
    "learning_starts": "int",
    "n_sampled_goal": "int",
    "target_update_interval": "int",
    "policy_delay": "int",
    "tau": "float",
    "gamma": "float",
    "target_policy_noise": "float",
    "target_noise_clip": "float",
    "learning_rate": "float or schedule",
    "ent_coef": "float or auto",
    "target_entropy": "float or auto",
    "uniform_warmup": "bool",
    "future_pairs": "bool",
    "stored_copies": "bool",
    "fractional_time_left": "bool",
    "policy_kwargs": "dict[str, Any]",
}


# ------------------------------------------------------------------ argument types
class ArgumentTypeError(TypeError):
    """An argument of a hierarchy or of one of its levels' learners has the wrong type (caught at the door)."""


def is_int(value: Any) -> bool:
    """An int (NumPy's too), not a bool."""
    return isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)


def is_number(value: Any) -> bool:
    """An int or a float (NumPy's too), not a bool."""
    return is_int(value) or isinstance(value, float | np.floating)


def _matches(value: Any, kind: str) -> bool:
    """Whether ``value`` is of one simple type of :data:`_CHECKED_TYPES`."""
    tests: dict[str, Callable[[Any], bool]] = {
        "int": is_int,
        "float": is_number,
        "bool": lambda item: isinstance(item, bool | np.bool_),
        "str": lambda item: isinstance(item, str),
        "None": lambda item: item is None,
        "list[int]": lambda item: isinstance(item, list | tuple) and all(is_int(entry) for entry in item),
        "dict[str, Any]": lambda item: isinstance(item, Mapping),
    }
    return tests[kind](value)


def describe(value: Any) -> str:
    """A value and its type for a message: ``'abc' (str)``."""
    return f"{value!r} ({type(value).__name__})"


def check_argument(owner: str, name: str, value: Any, kinds: list[str]) -> None:
    """
    Raise a ``TypeError`` naming the argument unless ``value`` is one of ``kinds``.

    :param owner: who takes the argument, e.g. ``HiTS`` or ``level 1 (high) of HiTS``
    :param name: the argument's name
    :param value: the value given
    :param kinds: the simple types of :data:`_CHECKED_TYPES` it may be
    """
    if any(_matches(value, kind) for kind in kinds):
        return
    expected = " or ".join(_TYPE_WORDS[kind] for kind in kinds)
    hint = ""
    if "int" in kinds and is_number(value) and float(value).is_integer():
        hint = f": pass {int(value)}"
    elif "int" in kinds and is_number(value):
        hint = ": it counts whole things"
    elif isinstance(value, str) and {"int", "float"} & set(kinds):
        hint = ": pass a number, not a string"
    raise ArgumentTypeError(f"{owner}: {name} must be {expected}, got {describe(value)}{hint}.")


def annotation_kinds(annotation: Any) -> list[str] | None:
    """
    The simple types of a (string) annotation such as ``"int | None"``; ``None`` when it names any other type,
    whose arguments the algorithm checks itself.
    """
    if not isinstance(annotation, str):
        return None
    kinds = [part.strip() for part in annotation.split("|")]
    return kinds if all(kind in _CHECKED_TYPES for kind in kinds) else None


def with_checked_arguments(init: Function, owner: str) -> Function:
    """
    Wrap a constructor so that each argument whose annotation combines simple types (``int | None``,
    ``float``, ``bool``, ...) is checked against it before the constructor runs.

    :param init: the ``__init__`` to wrap
    :param owner: the class name for the messages
    """
    signature = inspect.signature(init)
    checked_kinds = {
        name: kinds
        for name, parameter in signature.parameters.items()
        if (kinds := annotation_kinds(parameter.annotation)) is not None
    }

    @functools.wraps(init)
    def checked_init(self: Any, *args: Any, **kwargs: Any) -> None:
        try:
            arguments = signature.bind(self, *args, **kwargs).arguments
        except TypeError:
            arguments = {}  # the constructor itself reports a wrong call
        for name, kinds in checked_kinds.items():
            if name in arguments:
                check_argument(owner, name, arguments[name], kinds)
        init(self, *args, **kwargs)

    return checked_init  # type: ignore[return-value]


def check_learner_arguments(kwargs: Mapping[str, Any], owner: str) -> None:
    """
    Check the types of a level learner's arguments (:data:`LEARNER_ARGUMENT_TYPES`) before SB3 sees them.

    :param kwargs: the level's merged arguments (defaults, ``learner_kwargs``, its own)
    :param owner: e.g. ``level 1 (high) of HiTS``
    """
    for name, expected in LEARNER_ARGUMENT_TYPES.items():
        if name not in kwargs:
            continue
        value = kwargs[name]
        if expected == "float or schedule":
            if not (is_number(value) or callable(value)):
                raise ArgumentTypeError(
                    f"{owner}: {name} must be a number or a schedule (a callable of the remaining progress), got "
                    f"{describe(value)}."
                )
        elif expected == "float or auto":
            if not (is_number(value) or (isinstance(value, str) and value.startswith("auto"))):
                raise ArgumentTypeError(
                    f"{owner}: {name} must be a number or 'auto' (or 'auto_0.1'), got {describe(value)}."
                )
        else:
            check_argument(owner, name, value, [expected])


def learner_argument_error(
    error: Exception, owner: str, given: Mapping[str, Any], build: Callable[[dict[str, Any]], Any]
) -> Exception:
    """
    An SB3 learner refused its arguments with an assertion or error that may not name the argument: find the one
    without which it builds, and say so.

    :param error: what the learner raised
    :param owner: e.g. ``level 0 (low) of HiTS``
    :param given: the arguments the user set (not the defaults)
    :param build: builds the learner from a dict of the user's arguments (the defaults added)
    :return: the error to raise (from ``error``)
    """
    for name in given:
        try:
            build({key: value for key, value in given.items() if key != name})
        except Exception:  # any failure: this argument is not the (only) culprit
            continue
        return ValueError(f"{owner}: its learner refused {name}={given[name]!r}: {error}")
    return ValueError(f"{owner}: its learner refused its arguments {dict(given)}: {error}")


# ------------------------------------------------------------------ env outputs
def check_batch_rewards(rewards: np.ndarray, n_goals: int, check_finite: bool = True) -> np.ndarray:
    """
    The env's ``compute_reward`` on a batch of goals must give one reward per goal (finite).

    :param rewards: what it returned
    :param n_goals: the batch size
    :param check_finite: also refuse NaN and infinite rewards
    :return: the rewards, shape ``(n_goals,)``
    """
    rewards = np.asarray(rewards)
    if rewards.size != n_goals or (rewards.ndim > 1 and rewards.shape[0] != n_goals):
        raise ValueError(
            f"The env's compute_reward(achieved_goal, desired_goal, info) returned shape {rewards.shape} for a batch "
            f"of {n_goals} goals: it must return one reward per goal, shape ({n_goals},). Hierarchies relabel whole "
            "batches of hindsight goals: vectorise it over the leading axis (e.g. "
            "-(np.linalg.norm(achieved_goal - desired_goal, axis=-1) > threshold))."
        )
    rewards = rewards.reshape(n_goals)
    if check_finite and not np.all(np.isfinite(rewards)):
        bad = int(np.flatnonzero(~np.isfinite(rewards))[0])
        raise ValueError(
            f"The env's compute_reward returned a non-finite reward ({rewards[bad]}) for goal {bad} of a batch of "
            f"{n_goals}. Fix compute_reward; set `model.check_finite = False` to skip this check."
        )
    return rewards


def probe_compute_reward(compute_reward: Callable[[np.ndarray, np.ndarray], np.ndarray], space: spaces.Dict) -> None:
    """
    Call the env's ``compute_reward`` on a batch of three goals, so that a reward function that is not vectorised
    fails when the model is built, not after hours of training.

    :param compute_reward: ``(achieved_goal, desired_goal) -> rewards``
    :param space: the env's Dict observation space
    """
    goal_space = space["achieved_goal"]
    assert isinstance(goal_space, spaces.Box)
    goals = np.zeros((3, *goal_space.shape), dtype=goal_space.dtype)
    check_batch_rewards(compute_reward(goals, goals.copy()), 3, check_finite=False)


def check_finite_step(
    algorithm: str, step: int, observations: Mapping[str, np.ndarray], rewards: np.ndarray, infos: list[dict]
) -> None:
    """
    Refuse an env step with a NaN or infinite observation or reward: one would turn every network parameter NaN.

    :param algorithm: the class name, for the message
    :param step: the env step (``num_timesteps`` after it, 1 for the first)
    :param observations: the VecEnv's observations after the step
    :param rewards: its rewards
    :param infos: its infos (terminal observations of envs that ended)
    """
    episode_ended = any("terminal_observation" in info for info in infos)
    # The common case in few NumPy calls (their overhead is the cost): details are worked out for a message only.
    values = np.concatenate([*(np.ravel(value) for value in observations.values()), np.ravel(rewards)])
    if not episode_ended and np.isfinite(values).all():
        return
    problems = []
    for key, values in observations.items():
        finite = np.isfinite(np.asarray(values)).reshape(len(values), -1).all(axis=1)
        if not finite.all():
            env_index = int(np.flatnonzero(~finite)[0])
            problems.append(f"observation[{key!r}] of env {env_index}: {np.asarray(values)[env_index]}")
    if not np.all(np.isfinite(rewards)):
        env_index = int(np.flatnonzero(~np.isfinite(rewards))[0])
        problems.append(f"reward of env {env_index}: {rewards[env_index]}")
    for env_index, info in enumerate(infos):
        terminal = info.get("terminal_observation")
        if isinstance(terminal, Mapping):
            for key, values in terminal.items():
                if not np.all(np.isfinite(values)):
                    problems.append(f"terminal observation[{key!r}] of env {env_index}: {values}")
    if problems:
        raise ValueError(
            f"{algorithm}: env step {step} returned a non-finite {'; '.join(problems)}. Training on it would turn "
            "every network parameter NaN: fix the env (or what it is given). Set `model.check_finite = False` to "
            "skip this check."
        )


# ------------------------------------------------------------------ loading
def saved_data(path: str | pathlib.Path | io.BufferedIOBase) -> dict[str, Any] | None:
    """
    The ``data`` record of a model zip (``None`` for file objects, which are left to SB3), with a clear error
    for a file that is not a whole model zip.

    :param path: what ``load`` was given (``.zip`` is added if missing, as SB3 does)
    """
    if not isinstance(path, str | pathlib.Path):
        return None
    path = pathlib.Path(path)
    if not path.exists() and path.with_name(path.name + ".zip").exists():
        path = path.with_name(path.name + ".zip")
    if not path.exists():
        return None  # SB3's own FileNotFoundError names the path
    problem = ""
    try:
        with zipfile.ZipFile(path) as archive:
            if "data" not in archive.namelist():
                problem = "it has no 'data' record"
            else:
                return dict(json.loads(archive.read("data")))
    except (zipfile.BadZipFile, EOFError, ValueError, OSError) as error:
        problem = str(error)
    raise ValueError(
        f"{path} is not a whole saved model ({problem}): the file was cut short (a save or copy interrupted) or was "
        "not written by `save`. Load an earlier save."
    )


def saved_kind(data: Mapping[str, Any]) -> str:
    """Which algorithm wrote a zip's data: ``HiTS``, ``HAC``, ``a hierarchy`` or ``an SB3 learner``."""
    if "high_reward" in data or "delta_t_max" in data:
        return "HiTS"
    if "top_reward" in data or "time_in_subgoal" in data:
        return "HAC"
    return "a hierarchy" if "n_levels" in data else "an SB3 learner"


def algorithm_of(model_class: type) -> str:
    """``HiTS`` or ``HAC`` for those classes and their subclasses, else ``a hierarchy``."""
    modules = {"HiTS": "sb3_hits.hits", "HAC": "sb3_hits.hac"}
    for klass in model_class.__mro__:
        if modules.get(klass.__name__) == klass.__module__:
            return klass.__name__
    return "a hierarchy"


def check_saved_hierarchy(path: Any, expected: str, kwargs: Mapping[str, Any]) -> None:
    """
    Before a hierarchy loads ``path``: it must hold a model of the same algorithm, and keyword arguments must not
    change its level count.

    :param path: what ``load`` was given
    :param expected: the loading class's algorithm, ``HiTS`` or ``HAC`` (``a hierarchy`` for either)
    :param kwargs: ``load``'s extra keyword arguments
    """
    data = saved_data(path)
    if data is None:
        return
    kind = saved_kind(data)
    levels = data.get("n_levels")
    if kind == "an SB3 learner":
        raise ValueError(
            f"{path} holds a single SB3 learner, not a {expected} hierarchy: load it with the class that saved it "
            "(e.g. FastSAC.load or SAC.load)."
        )
    if expected != "a hierarchy" and kind not in (expected, "a hierarchy"):
        raise ValueError(f"{path} holds a {levels}-level {kind} model, not {expected}: load it with {kind}.load.")
    if "n_levels" in kwargs and kwargs["n_levels"] != levels:
        raise ValueError(
            f"{path} holds a {levels}-level {kind}; n_levels={kwargs['n_levels']} was asked: the levels' networks "
            "are saved with their count. Leave n_levels out."
        )


def check_saved_learner(path: Any, expected: str) -> None:
    """
    Before a single learner (FastSAC) loads ``path``: it must not hold a hierarchy.

    :param path: what ``load`` was given
    :param expected: the loading class's name
    """
    data = saved_data(path)
    if data is not None and saved_kind(data) != "an SB3 learner":
        kind = saved_kind(data)
        loader = f"{kind}.load" if kind in ("HiTS", "HAC") else "HiTS.load or HAC.load"
        raise ValueError(
            f"{path} holds a {data.get('n_levels')}-level {kind} model, not a single {expected}: load it with "
            f"{loader} (its levels are then model.levels)."
        )


def check_loaded_buffers(buffers: Any, model: Any, path: Any) -> None:
    """
    Replay buffers loaded into a hierarchy must be one per level, each storing what that level stores.

    :param buffers: the unpickled file
    :param model: the hierarchy loading them
    :param path: the file, for the messages
    """
    owner = f"{type(model).__name__} ({model.n_levels} levels)"
    if not isinstance(buffers, dict) or not all(isinstance(key, str) for key in buffers):
        raise ValueError(
            f"{path} holds a {type(buffers).__name__}, not the replay buffers of a hierarchy (a dict with one buffer "
            f"per level, written by save_replay_buffer of HiTS or HAC), so {owner} cannot use it."
        )
    expected = {f"level_{level}" for level in range(model.n_levels)}
    if set(buffers) != expected:
        raise ValueError(
            f"{path} holds the replay buffers of {sorted(buffers)}, but {owner} has {sorted(expected)}: the file "
            "comes from a hierarchy with another level count."
        )
    for level, learner in enumerate(model.levels):
        saved, own = buffers[f"level_{level}"], learner.replay_buffer
        saved_layout, own_layout = buffer_layout(saved), buffer_layout(own)
        if saved_layout != own_layout:
            raise ValueError(
                f"{path}: the buffer of level {level} stores {saved_layout}, while level {level} of {owner} stores "
                f"{own_layout}: the file comes from another algorithm or env (e.g. HiTS's buffers loaded into HAC)."
            )


def buffer_layout(buffer: Any) -> str:
    """What a level's replay buffer stores: its class, observation shapes, action shape and whether goals are timed."""
    observation_space = getattr(buffer, "observation_space", None)
    if isinstance(observation_space, spaces.Dict):
        shapes = ", ".join(f"{key} {space.shape}" for key, space in observation_space.spaces.items())
    else:
        shapes = str(getattr(observation_space, "shape", None))
    action_shape = getattr(getattr(buffer, "action_space", None), "shape", None)
    timed = ", timed goals" if getattr(buffer, "timed_goals", False) else ""
    return f"{type(buffer).__name__}(observations {shapes}; actions {action_shape}{timed})"


def resolve_env(env: Any) -> Any:
    """
    An env id given to ``load`` made into an env (SB3's ``load`` takes env instances only); the ids of
    ``sb3_hits_envs`` are registered on demand.

    :param env: an env, a VecEnv, ``None`` or a registered id
    """
    if not isinstance(env, str):
        return env
    if env not in gym.registry:
        with contextlib.suppress(ImportError):
            import sb3_hits_envs  # noqa: F401
    # As SB3 makes envs from ids (rgb_array rendering where the env offers it); an unknown id: Gymnasium's error
    # names the closest registered one.
    return maybe_make_env(env, verbose=0)


def check_single_env(env: Any, caller: str) -> None:
    """
    Refuse a VecEnv where one Gymnasium env is needed.

    :param env: the env given
    :param caller: the function, for the message
    """
    if isinstance(env, VecEnv):
        raise TypeError(
            f"{caller} runs one Gymnasium env (it ends each episode at the subgoal budget itself), got a "
            f"{type(env).__name__} of {env.num_envs} env(s): pass one env, e.g. gym.make(env_id) (or vec_env.envs[0] "
            "of a DummyVecEnv)."
        )
    if not isinstance(env, gym.Env):
        raise TypeError(f"{caller} needs a Gymnasium env, got {describe(env)}.")
