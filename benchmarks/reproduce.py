"""
Reproduction runs: several seeds of HiTS, HAC, HAC+time or SAC+HER on one env, resumable.

    python benchmarks/reproduce.py run --algo hits --env Drawbridge-v1 --seeds 0 1 2 --steps 500000 --workers 2
    python benchmarks/reproduce.py report --env Drawbridge-v1

``run`` trains each seed in its own worker process (one torch thread each), evaluates the deterministic policy
every ``--eval-every`` steps (success rate and return; hierarchies end episodes at their subgoal budget, as in
training; beside them each CSV row holds training windows: the success rate of the last 100 training episodes
and, for hierarchies, the share of the last 100 timed subgoals the lower level achieved and their mean Δt) and
checkpoints after every evaluation: model, replay buffers, RNG states and the number of CSV rows, switched
together by one atomic pointer file (``<run>/CURRENT`` naming the version folder ``<run>/v<steps>-<id>/``), so
that a kill at any instant leaves the previous checkpoint or the new one, whole. Started again with the same
arguments, a run continues where its last checkpoint stopped (the episode that was running is lost; later CSV
rows are dropped, the file replaced atomically); a second process on the same run is refused (a lock per run), and
workers end when the command that started them dies. Models and RNG states are committed under
``benchmarks/results/<env>/checkpoints/``; replay buffers stay in ``benchmarks/checkpoints/`` (not in git, one file
per version), so a run resumed on a fresh clone goes on with empty buffers (a
hierarchy's trained levels refill them for their ``learning_starts`` steps before they train again) and says so
in ``<run>.resumes.txt``. Hyperparameters come from the rl-zoo files in ``rl_zoo_hyperparams/``
(``--hyperparams`` to choose another file). New runs train every level with :class:`~sb3_hits.FastSAC`
(``--learner SAC`` for SB3's own, ``--learner jax`` for :class:`~sb3_hits.jax_sac.JaxSAC`; ``--tag`` names such a
variant ``<algo>-<tag>_seed<k>``); ``--set KEY=VALUE`` overrides one hyperparameter of the file (dotted keys
reach nested ones: ``--set learner_kwargs.batch_size=256``) and needs a ``--tag``. Overrides, ``--learner`` and
``--hyperparams`` shape new runs only: a resumed run goes on
with the settings saved in its model (and says so if the command asks for others). ``report`` reads every run's
CSV under ``benchmarks/results/<env>/`` and writes a learning-curve plot (mean ± std over seeds, ``curves.png``),
each seed's curve (``seeds.png``, the paper's Fig. S2), each hierarchy seed's training subgoal achievement rate
(``subgoals.png``, for runs that logged it) and a markdown table; ``overview`` draws every env's runs
that the README's Status table reports in one figure (``benchmarks/results/overview.png``); ``learners``
compares an algorithm's runs trained with FastSAC and with SB3's SAC (``<env>/learners.png`` and
``learners.md``).
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import multiprocessing
import os
import pathlib
import pickle
import random
import shlex
import shutil
import time
import zipfile
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from crash_safe import (
    POINTER,
    Checkpoint,
    RunLockedError,
    crash_point,
    end_with_parent,
    fsync_path,
    new_version,
    read_pointer,
    run_lock,
    write_atomic,
    write_csv_atomic,
    write_pointer,
)
from run_records import (
    as_recorded_json,
    defaults_version_of,
    learner_label,
    merged_command,
    on_current_defaults,
    settings_flags,
    settings_label,
)

from sb3_hits.cli import HYPERPARAMS_DIR
from sb3_hits.common import DEFAULTS_VERSION

if TYPE_CHECKING:
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    from sb3_hits.common import HierarchicalAlgorithm

ROOT = pathlib.Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
# Models and RNG states (small) are committed beside the results, so that a later run on a fresh clone can
# resume; replay buffers (hundreds of MB at the paper's sizes) stay on this machine only.
CHECKPOINTS = ROOT / "benchmarks" / "checkpoints"
HYPERPARAMS = HYPERPARAMS_DIR
# The SAC+HER baseline's buffer beyond the yml's HER settings: goals from strictly later transitions, drawn as
# stored copies (the released one-level agent).
SAC_HER_BUFFER = {"future_offset": 1, "hindsight_sampling": "copies"}
# `--learner`: FastSAC (the default), SB3's SAC, or JaxSAC (the `jax` extra).
LEARNER_NAMES = ("FastSAC", "SAC", "jax")
# Where JAX keeps compiled updates between runs (a seed or a resume then skips the compilation).
JAX_CACHE = CHECKPOINTS / "jax_cache"
# Envs whose objective is the return (the paper's Drawbridge and Ball in cup); the others report success.
RETURN_ENVS = ("Drawbridge-v1", "BallInCup-v1")
CSV_FIELDS = ("steps", "success_rate", "mean_return", "wall_seconds")
# Training-time windows (the last 100 training episodes / timed subgoals before the evaluation, as SB3's rollout
# logs): empty in rows written before these columns existed, and the subgoal columns empty for SAC+HER.
TRAINING_FIELDS = ("train_success_rate", "subgoal_achievement_rate", "mean_delta_t")
# A run that resumed without its replay buffers says so, with the steps, in a file of this suffix beside its CSV.
RESUME_NOTE_SUFFIX = ".resumes.txt"
# How such a note says that the trained levels refilled the buffers (followed by the steps).
REFILL_NOTE = "its trained levels refilled them for "
# The paper's Fig. 4 (mean over ~30 seeds; SPEC §4): {env: (steps, {algo: value})}.
PAPER: dict[str, tuple[float, dict[str, float]]] = {
    "Platforms-v1": (5e6, {"hits": 0.86, "hac": 0.40, "hac_time": 0.03, "sac": 0.0}),
    "Drawbridge-v1": (5e5, {"hits": -745, "hac": -920, "sac": -865}),
    "Tennis2D-v1": (2e7, {"hits": 0.36, "hac": 0.01, "sac": 0.11}),
    "PendulumHAC-v1": (1.5e5, {"hits": 0.95, "hac": 0.9, "sac": 0.0}),
    "UR5Reacher-v1": (1.5e5, {"hits": 1.0, "hac": 1.0, "sac": 1.0}),
    "AntFourRooms-v1": (1.2e6, {"hits": 0.92, "hac": 0.95, "sac": 0.32}),
    "BallInCup-v1": (3e5, {"hits": 960, "hac": 910, "sac": 970}),
}
# The paper's Platforms and Tennis2D ran on Box2D.
PAPER["PlatformsBox2D-v1"] = PAPER["Platforms-v1"]
PAPER["Tennis2DBox2D-v1"] = PAPER["Tennis2D-v1"]
# The original's runtime per seed on one Xeon 8360Y core (SPEC §4), in minutes per 1e5 env steps.
PAPER_MINUTES_PER_1E5 = {
    "Platforms-v1": 12 * 60 / 50,
    "Drawbridge-v1": 0.5 * 60 / 5,
    "Tennis2D-v1": 28 * 60 / 200,
    "UR5Reacher-v1": 0.7 * 60 / 5,
    "AntFourRooms-v1": 1.6 * 60 / 12,
}
PAPER_MINUTES_PER_1E5["PlatformsBox2D-v1"] = PAPER_MINUTES_PER_1E5["Platforms-v1"]
PAPER_MINUTES_PER_1E5["Tennis2DBox2D-v1"] = PAPER_MINUTES_PER_1E5["Tennis2D-v1"]
# The overview's algorithms and their colours, the algorithms every panel names when it has no run of one, and
# the envs of the paper it draws (its Fig. 4).
OVERVIEW_ALGOS = {"hits": "tab:blue", "hac": "tab:orange", "hac_time": "tab:green", "sac": "tab:red"}
OVERVIEW_PANEL_ALGOS = ("hits", "hac", "sac")
ALGO_LABELS = {"hits": "HiTS", "hac": "HAC", "hac_time": "HAC+time", "sac": "SAC+HER"}
OVERVIEW_ENVS = (
    "Platforms-v1",
    "Drawbridge-v1",
    "Tennis2D-v1",
    "PendulumHAC-v1",
    "UR5Reacher-v1",
    "AntFourRooms-v1",
    "BallInCup-v1",
)
# The earlier runs the overview draws where an algorithm has no run on the current defaults, if not its untagged
# ones: those the README's Status table reported, the released code's testing (``released``) on Platforms and
# Tennis2D, and on Platforms the best setting measured beside it.
OVERVIEW_TAGS: dict[str, dict[str, list[str]]] = {
    "Platforms-v1": {"hits": ["released", "copies"]},
    "PlatformsBox2D-v1": {"hits": ["released"]},
    "Tennis2D-v1": {"hits": ["released"]},
    "Tennis2DBox2D-v1": {"hits": ["released"]},
}


def load_settings(algo: str, env_id: str, path: pathlib.Path | None = None) -> dict[str, Any]:
    """
    The keyword arguments of one algorithm on one env from an rl-zoo style yml file.

    :param algo: ``hits``, ``hac``, ``hac_time`` or ``sac``
    :param env_id: registered env id
    :param path: yml file (default ``rl_zoo_hyperparams/<algo>.yml``; HAC+time reads ``hac.yml``)
    :return: constructor keyword arguments (``policy`` and ``n_timesteps`` removed)
    """
    import yaml

    path = path or HYPERPARAMS / f"{'hac' if algo == 'hac_time' else algo}.yml"
    entries = yaml.safe_load(path.read_text())
    if env_id not in entries:
        raise KeyError(f"{path} has no entry for {env_id}; it has {sorted(entries)}.")
    settings = _evaluate_dict_strings(dict(entries[env_id]))
    for key in ("policy", "n_timesteps", "normalize", "n_envs", "env_wrapper", "replay_buffer_class"):
        settings.pop(key, None)
    if algo == "hac_time":
        settings["time_in_subgoal"] = True
    return settings


def apply_overrides(settings: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """
    ``settings`` with ``KEY=VALUE`` overrides applied; values are read as YAML, dotted keys reach nested settings,
    integers index lists (HAC's ``level_kwargs.1.target_entropy=-13.2``).

    Numbers such as ``1e-3``, which YAML 1.1 reads as strings, become floats.

    :param settings: keyword arguments from :func:`load_settings`
    :param overrides: e.g. ``["subgoal_budget=20", "learner_kwargs.batch_size=256"]``
    :return: a new dict (``settings`` is not changed)
    """
    import yaml

    settings = copy.deepcopy(settings)
    for override in overrides:
        key, separator, text = override.partition("=")
        if not separator or not key:
            raise ValueError(f"Override {override!r} is not KEY=VALUE (e.g. subgoal_budget=20).")
        *parents, leaf = key.split(".")
        target: Any = settings
        for parent in parents:
            target = _child(target, parent, override)
        if isinstance(target, list):
            target[_list_index(target, leaf, override)] = _parse_value(yaml.safe_load(text))
        else:
            target[leaf] = _parse_value(yaml.safe_load(text))
    return settings


def parse_env_kwargs(pairs: list[str]) -> dict[str, Any]:
    """
    ``KEY=VALUE`` pairs as a dict of env constructor arguments, values read as YAML.

    :param pairs: e.g. ``["original_platform1_velocity=false"]``
    :return: ``{"original_platform1_velocity": False}``
    """
    import yaml

    env_kwargs: dict[str, Any] = {}
    for pair in pairs:
        key, separator, text = pair.partition("=")
        if not separator or not key.isidentifier():
            raise ValueError(f"--env-kwarg {pair!r} is not NAME=VALUE (e.g. original_platform1_velocity=false).")
        value = yaml.safe_load(text)
        # A quoted value stays a string; an unquoted 1e-3 (a string to YAML 1.1) becomes a float.
        quoted = text.strip().startswith(("'", '"'))
        env_kwargs[key] = value if quoted else _parse_value(value)
    return env_kwargs


def _child(container: Any, name: str, override: str) -> Any:
    """The nested setting ``name`` of a dict (created if missing) or list (by index)."""
    if isinstance(container, list):
        child = container[_list_index(container, name, override)]
    elif isinstance(container, dict):
        child = container.setdefault(name, {})
    else:
        child = None
    if not isinstance(child, (dict, list)):
        raise ValueError(f"Override {override!r}: {name!r} is not a nested setting.")
    return child


def _list_index(container: list[Any], name: str, override: str) -> int:
    """``name`` as an index into ``container``, with an error naming the valid range."""
    if not name.isdigit() or int(name) >= len(container):
        raise ValueError(
            f"Override {override!r}: {name!r} must index a list of {len(container)} (0 to {len(container) - 1})."
        )
    return int(name)


def _parse_value(value: Any) -> Any:
    """A YAML scalar, with the strings YAML 1.1 leaves unparsed (``1e-3``, ``5E4``) read as floats."""
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def _evaluate_dict_strings(settings: dict[str, Any]) -> dict[str, Any]:
    """rl-zoo writes nested arguments as strings such as ``"dict(net_arch=[64, 64])"``: turn them into dicts."""
    for key, value in settings.items():
        if isinstance(value, str) and value.startswith("dict("):
            settings[key] = eval(value, {"dict": dict})
        elif isinstance(value, dict):
            settings[key] = _evaluate_dict_strings(dict(value))
    return settings


def make_env(env_id: str, env_kwargs: dict[str, Any] | None = None) -> Any:
    """The env of a run: its id for the algorithms to make, or, with ``env_kwargs``, an instance made with them."""
    if not env_kwargs:
        return env_id
    import gymnasium as gym

    import sb3_hits_envs  # noqa: F401

    return gym.make(env_id, **env_kwargs)


def make_model(
    algo: str,
    env_id: str,
    seed: int,
    settings: dict[str, Any],
    learner: str = "FastSAC",
    env_kwargs: dict[str, Any] | None = None,
) -> Any:
    """
    Build a fresh model (SAC+HER for ``sac``) whose levels are ``learner`` (FastSAC, SB3's SAC or ``jax``: JaxSAC).

    :param env_kwargs: keyword arguments of the env's constructor (e.g. ``original_platform1_velocity``)
    """
    import sb3_hits_envs  # noqa: F401
    from sb3_hits import HAC, HiTS

    learner_class = learner_class_named(learner)
    env = make_env(env_id, env_kwargs)
    if algo == "hits":
        return HiTS("MultiInputPolicy", env, seed=seed, low_class=learner_class, high_class=learner_class, **settings)
    if algo in ("hac", "hac_time"):
        level_classes = [learner_class] * settings.get("n_levels", 2)
        return HAC("MultiInputPolicy", env, seed=seed, level_classes=level_classes, **settings)
    if algo == "sac":
        return make_sac_her(env_id, env, seed, settings, learner_class)
    raise ValueError(f"Unknown algo {algo!r}: use hits, hac, hac_time or sac.")


def make_sac_her(
    env_id: str, env: Any, seed: int, settings: dict[str, Any], learner_class: type[OffPolicyAlgorithm]
) -> OffPolicyAlgorithm:
    """
    The SAC+HER baseline as the paper ran it: a one-level agent with a log-sigmoid critic (its rewards are ≤ 0, as
    the hierarchies' levels) and the hierarchies' replay buffer: hindsight goals from strictly later transitions,
    drawn as stored copies, restricted by the env's hindsight goal filter (Tennis2D: the second bounce).

    :param env_id: the env's id
    :param env: the env (its id or an instance)
    :param seed: the seed
    :param settings: the yml entry's settings (``replay_buffer_kwargs`` hold HER's k and strategy)
    :param learner_class: FastSAC, SB3's SAC or JaxSAC
    """
    import gymnasium as gym

    from sb3_hits.buffers import HierarchicalReplayBuffer
    from sb3_hits.policies import resolve_level_policy

    # The buffer cannot sample before the first episode ends.
    episode_length = gym.spec(env_id).max_episode_steps or 0
    buffer_kwargs = {**SAC_HER_BUFFER, **settings.get("replay_buffer_kwargs", {})}
    settings = {
        **settings,
        "learning_starts": max(settings.get("learning_starts", 100), episode_length),
        "replay_buffer_kwargs": buffer_kwargs,
    }
    policy = resolve_level_policy(learner_class, "MultiInputPolicy", negative_critic=True)
    return learner_class(policy, env, seed=seed, replay_buffer_class=HierarchicalReplayBuffer, **settings)


def evaluate(model: Any, env_id: str, n_episodes: int, env_kwargs: dict[str, Any] | None = None) -> tuple[float, float]:
    """Deterministic success rate and mean return, on fixed evaluation seeds."""
    import gymnasium as gym

    from sb3_hits.common import HierarchicalAlgorithm
    from sb3_hits.evaluation import evaluate_hierarchy

    env = gym.make(env_id, **(env_kwargs or {}))
    if isinstance(model, HierarchicalAlgorithm):
        # Drawbridge's return is -(steps to the goal), -T on failure: an episode the budget ends counts -T.
        failure_return = None
        if env_id == "Drawbridge-v1":
            assert env.spec is not None and env.spec.max_episode_steps is not None, "Drawbridge-v1 has a time limit"
            failure_return = -float(env.spec.max_episode_steps)
        result = evaluate_hierarchy(
            model, env, n_episodes, deterministic=True, seed=100_000, failure_return=failure_return
        )
        return result["success_rate"], result["mean_return"]
    successes, returns = [], []
    for episode in range(n_episodes):
        observation, _ = env.reset(seed=100_000 + episode)
        episode_return, success, done = 0.0, False, False
        while not done:
            action, _ = model.predict(observation, deterministic=True)
            observation, reward, terminated, truncated, info = env.step(action)
            episode_return += float(reward)
            success |= bool(info.get("is_success", False))
            done = terminated or truncated
        successes.append(success)
        returns.append(episode_return)
    return float(np.mean(successes)), float(np.mean(returns))


def run_paths(algo: str, env_id: str, seed: int, tag: str = "") -> tuple[pathlib.Path, pathlib.Path]:
    """Checkpoint folder (model and RNG states, committed) and result CSV of one run."""
    name = f"{algo}-{tag}_seed{seed}" if tag else f"{algo}_seed{seed}"
    return RESULTS / env_id / "checkpoints" / name, RESULTS / env_id / f"{name}.csv"


def recorded_env_kwargs(env_id: str, run: str) -> dict[str, Any]:
    """
    The env keyword arguments a run was trained with, from its JSON record.

    :param env_id: the run's env, e.g. ``Platforms-v1``
    :param run: the run's name, e.g. ``hits-origvelocity_seed1``
    :return: the keyword arguments (empty for a run made with the env's defaults or without a record)
    """
    record = RESULTS / env_id / f"{run}.json"
    return json.loads(record.read_text()).get("env_kwargs", {}) if record.exists() else {}


def resume_note_path(folder: pathlib.Path) -> pathlib.Path:
    """Where a run notes each resume without its replay buffers: ``<run>.resumes.txt`` beside its CSV."""
    return folder.parent.parent / f"{folder.name}{RESUME_NOTE_SUFFIX}"


def learner_class_named(name: str) -> type[OffPolicyAlgorithm]:
    """The levels' learner (SAC+HER's class): ``FastSAC``, SB3's ``SAC`` or ``jax`` (JaxSAC, the ``jax`` extra)."""
    from stable_baselines3 import SAC

    from sb3_hits import FastSAC
    from sb3_hits.common import learner_class_named as hierarchy_learner

    if name == "jax":
        return hierarchy_learner("jax")
    classes: dict[str, type[OffPolicyAlgorithm]] = {"FastSAC": FastSAC, "SAC": SAC}
    return classes[name]


def buffers_folder(folder: pathlib.Path) -> pathlib.Path:
    """Where a run's replay buffers live, a file per checkpoint version: outside git, under benchmarks/checkpoints/."""
    return CHECKPOINTS / folder.parent.parent.name / f"{folder.name}_buffers"


def legacy_buffer_path(folder: pathlib.Path) -> pathlib.Path:
    """The one replay-buffers file of a run checkpointed before checkpoints were versioned."""
    return CHECKPOINTS / folder.parent.parent.name / f"{folder.name}_buffers.pkl"


def lock_path(folder: pathlib.Path) -> pathlib.Path:
    """A run's lock file: on this machine's disk beside its buffers (a lock shared through git would mean nothing)."""
    return CHECKPOINTS / folder.parent.parent.name / f"{folder.name}.lock"


def buffer_path(folder: pathlib.Path) -> pathlib.Path:
    """The replay buffers of a run's current checkpoint (only the machine that trained it has them)."""
    checkpoint = read_pointer(folder)
    if checkpoint is None:
        return legacy_buffer_path(folder)
    return buffers_folder(folder) / f"{checkpoint.version}.pkl"


def checkpoint_files(folder: pathlib.Path) -> pathlib.Path:
    """
    The folder of a run's current ``model.zip`` and ``rng.pkl``: the version its pointer names, or the run's
    folder itself for a checkpoint written before checkpoints were versioned.

    :param folder: the run's checkpoint folder (:func:`run_paths`)
    """
    checkpoint = read_pointer(folder)
    return folder if checkpoint is None else folder / checkpoint.version


def rng_states(model: Any) -> dict[str, Any]:
    """The random number generators' states a run goes on with (a hierarchy's own generator included)."""
    import torch as th

    # SB3 samples replay batches from NumPy's global generator: its state is part of the run.
    states = {"numpy": np.random.get_state(), "torch": th.get_rng_state(), "python": random.getstate()}  # noqa: NPY002
    hierarchy_rng = getattr(model, "_rng", None)
    if isinstance(hierarchy_rng, np.random.Generator):
        states["hierarchy"] = hierarchy_rng.bit_generator.state
    return states


def set_rng_states(model: Any, states: dict[str, Any]) -> None:
    """Restore :func:`rng_states` (checkpoints from before the hierarchy's generator was saved lack it)."""
    import torch as th

    np.random.set_state(states["numpy"])  # noqa: NPY002
    th.set_rng_state(states["torch"])
    random.setstate(states["python"])
    if "hierarchy" in states and isinstance(getattr(model, "_rng", None), np.random.Generator):
        model._rng.bit_generator.state = states["hierarchy"]


def save_checkpoint(model: Any, folder: pathlib.Path, csv_rows: int, wall_seconds: float) -> Checkpoint:
    """
    Write model, RNG states and replay buffers as a new checkpoint version and switch to it in one atomic
    replace of the run's pointer, which also records the results rows that belong to it; older versions are
    removed only after the switch. A kill at any instant leaves the previous checkpoint or this one, whole.

    :param model: the model
    :param folder: the run's checkpoint folder
    :param csv_rows: the evaluation rows of the run's CSV up to and including this checkpoint's
    :param wall_seconds: training wall-clock seconds so far
    :return: the new checkpoint
    """
    version = new_version(model.num_timesteps)
    staging = folder / f"{version}.partial"
    staging.mkdir(parents=True)
    model.save(staging / "model.zip")
    crash_point("checkpoint.model-written")
    (staging / "rng.pkl").write_bytes(pickle.dumps(rng_states(model)))
    for path in (staging / "model.zip", staging / "rng.pkl", staging):
        fsync_path(path)
    crash_point("checkpoint.rng-written")
    buffers = buffers_folder(folder) / f"{version}.pkl"
    buffers.parent.mkdir(parents=True, exist_ok=True)
    partial_buffers = buffers.with_name(f"{version}.partial.pkl")
    model.save_replay_buffer(partial_buffers)
    fsync_path(partial_buffers)
    crash_point("checkpoint.buffers-partial")
    partial_buffers.replace(buffers)
    fsync_path(buffers.parent)
    crash_point("checkpoint.buffers-written")
    staging.rename(folder / version)
    fsync_path(folder)
    crash_point("checkpoint.version-renamed")
    checkpoint = Checkpoint(version, int(model.num_timesteps), csv_rows, round(wall_seconds, 1))
    write_pointer(folder, checkpoint)
    remove_stale_files(folder, version)
    return checkpoint


def remove_stale_files(folder: pathlib.Path, version: str | None) -> None:
    """
    Remove what is not part of a run's current checkpoint: other versions and their buffers, unfinished saves,
    and the files of the layout from before versioned checkpoints.

    :param folder: the run's checkpoint folder
    :param version: the current version (``None``: no checkpoint yet, everything found is left over)
    """
    stale: list[pathlib.Path] = []
    if folder.exists():
        stale += [path for path in folder.iterdir() if path.name not in (POINTER, version)]
    if buffers_folder(folder).exists():
        stale += [path for path in buffers_folder(folder).iterdir() if path.name != f"{version}.pkl"]
    legacy = [folder.with_name(folder.name + suffix) for suffix in (".old", ".saving")]
    legacy += [legacy_buffer_path(folder), legacy_buffer_path(folder).with_suffix(".saving.pkl")]
    for path in stale + [path for path in legacy if path.exists()]:
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink()
        crash_point("checkpoint.stale-removed")


def recover_checkpoint(folder: pathlib.Path) -> Checkpoint | None:
    """
    The run's current checkpoint after any interrupted save, with everything else in its folder removed.
    A run checkpointed before checkpoints were versioned (``<run>/`` with ``<run>.old/`` and ``<run>.saving/``
    leftovers) is first moved to a version of its own (:func:`migrate_legacy_checkpoint`).

    :param folder: the run's checkpoint folder
    :return: the checkpoint (``None``: the run has none and starts afresh)
    """
    checkpoint = read_pointer(folder) or migrate_legacy_checkpoint(folder)
    if checkpoint is not None and not (folder / checkpoint.version / "model.zip").exists():
        raise FileNotFoundError(
            f"{folder / POINTER} names checkpoint {checkpoint.version}, which is missing from {folder}: restore the "
            "folder from git, or delete the run's checkpoint folder and CSV to start it afresh."
        )
    remove_stale_files(folder, checkpoint.version if checkpoint is not None else None)
    return checkpoint


def legacy_checkpoint(folder: pathlib.Path) -> tuple[pathlib.Path | None, pathlib.Path | None]:
    """
    The latest whole checkpoint of the layout from before versioned checkpoints, and its replay buffers.

    That layout saved the model into ``<run>.saving/``, replaced the buffers file, wrote the RNG states, then
    renamed ``<run>`` to ``<run>.old`` and ``<run>.saving`` to ``<run>``, then deleted ``<run>.old``. So
    ``<run>`` (or, between the renames, ``<run>.old``) is whole; buffers written after ``<run>.saving``'s model
    belong to that unfinished save, which is the latest whole checkpoint if its RNG states were written after
    them, and to no whole checkpoint else.

    :param folder: the run's checkpoint folder
    :return: the checkpoint's folder (``None``: no legacy checkpoint) and its buffers (``None``: none that match)
    """
    staging, previous = folder.with_name(folder.name + ".saving"), folder.with_name(folder.name + ".old")
    whole = [path for path in (folder, previous) if (path / "model.zip").exists() and (path / "rng.pkl").exists()]
    current = whole[0] if whole else None
    buffers = legacy_buffer_path(folder)
    if not buffers.exists():
        return current, None
    staged_model = staging / "model.zip"
    if not staged_model.exists() or buffers.stat().st_mtime_ns < staged_model.stat().st_mtime_ns:
        return current, buffers
    if _is_complete_staging(staging, buffers):
        return staging, buffers
    return current, None


def _is_complete_staging(staging: pathlib.Path, buffers: pathlib.Path) -> bool:
    """Whether a legacy ``<run>.saving/`` got its RNG states after the buffers, whole (its renames alone missing)."""
    rng = staging / "rng.pkl"
    if not rng.exists() or rng.stat().st_mtime_ns < buffers.stat().st_mtime_ns:
        return False
    try:
        pickle.loads(rng.read_bytes())
        with zipfile.ZipFile(staging / "model.zip") as archive:
            return archive.testzip() is None
    except (pickle.UnpicklingError, EOFError, zipfile.BadZipFile, ValueError):
        return False


def saved_steps(model_zip: pathlib.Path) -> int:
    """The env steps a saved SB3 model had trained (read from the zip's data, without loading the model)."""
    with zipfile.ZipFile(model_zip) as archive:
        return int(json.loads(archive.read("data"))["num_timesteps"])


def migrate_legacy_checkpoint(folder: pathlib.Path) -> Checkpoint | None:
    """
    Give a checkpoint of the layout from before versioned checkpoints (:func:`legacy_checkpoint`) a version
    and a pointer. Files are copied (the buffers linked) before the pointer is written, so a kill meanwhile
    leaves the old layout as it was.

    :param folder: the run's checkpoint folder
    :return: the checkpoint (``None``: there is no legacy checkpoint either)
    """
    source, buffers = legacy_checkpoint(folder)
    if source is None:
        return None
    steps = saved_steps(source / "model.zip")
    rows = _legacy_rows(folder.parent.parent / f"{folder.name}.csv", steps)
    version = new_version(steps)
    staging = folder / f"{version}.partial"
    staging.mkdir(parents=True)
    for name in ("model.zip", "rng.pkl"):
        shutil.copy2(source / name, staging / name)
    if buffers is not None:
        buffers_folder(folder).mkdir(parents=True, exist_ok=True)
        try:
            os.link(buffers, buffers_folder(folder) / f"{version}.pkl")
        except OSError:  # a file system without hard links
            shutil.copy2(buffers, buffers_folder(folder) / f"{version}.pkl")
    staging.rename(folder / version)
    crash_point("migrate.version-renamed")
    wall_seconds = float(rows[-1]["wall_seconds"]) if rows else 0.0
    checkpoint = Checkpoint(version, steps, len(rows), wall_seconds)
    write_pointer(folder, checkpoint)
    return checkpoint


def _legacy_rows(csv_path: pathlib.Path, steps: int) -> list[dict[str, str]]:
    """
    The rows of a legacy run's CSV that belong to its checkpoint at ``steps``: whole rows in increasing steps up
    to it (the layout appended an evaluation's row before its save, so one more row, or half of one, may follow).
    """
    if not csv_path.exists():
        return []
    kept: list[dict[str, str]] = []
    with csv_path.open(newline="") as handle:
        for row in csv.DictReader(handle):
            try:
                row_steps = int(float(row["steps"]))
                [float(row[field]) for field in CSV_FIELDS]
            except (TypeError, ValueError):
                break
            if row_steps > steps or (kept and row_steps <= int(float(kept[-1]["steps"]))):
                break
            kept.append(row)
    return kept


def load_checkpoint(
    algo: str, env_id: str, folder: pathlib.Path, learner: str, env_kwargs: dict[str, Any] | None = None
) -> Any:
    """
    Restore a model (SAC+HER as the ``learner`` class it was trained with) from its run's current checkpoint,
    its RNG states and, where this machine has them (:func:`buffer_path`), its replay buffers.
    """
    import gymnasium as gym

    import sb3_hits_envs  # noqa: F401
    from sb3_hits import HAC, HiTS

    # The hierarchies' zips name their levels' classes; a SAC+HER zip is loaded by the class it ran with.
    model_classes: dict[str, type[HierarchicalAlgorithm | OffPolicyAlgorithm]] = {
        "hits": HiTS,
        "hac": HAC,
        "hac_time": HAC,
        "sac": learner_class_named(learner),
    }
    files = checkpoint_files(folder)
    model = model_classes[algo].load(files / "model.zip", env=gym.make(env_id, **(env_kwargs or {})))
    buffers = buffer_path(folder)
    if buffers.exists():  # a fresh clone has the model but not the buffers: they stay empty
        model.load_replay_buffer(buffers)
    set_rng_states(model, pickle.loads((files / "rng.pkl").read_bytes()))
    return model


def start_refill(model: Any) -> dict[int, int]:
    """
    Let a hierarchy resumed without its replay buffers refill them before its levels train again.

    On empty buffers a level would spend its gradient steps on its first few transitions, which is why a run
    starts with ``learning_starts`` steps without training. Each level waits its ``learning_starts`` again and
    acts with its trained policy meanwhile (not uniformly at random: it is trained). The change lasts for this
    process only: a hierarchy rebuilds its levels' warm-up settings from its arguments when it is loaded, so a
    run stopped during the refill trains at once on the buffers it saved (runs here evaluate, and checkpoint, no
    sooner than their ``learning_starts``). SAC+HER trains at once, as before (SB3's warm-up acts uniformly at
    random).

    :param model: the resumed model
    :return: each level's own ``learning_starts`` (empty for SAC+HER)
    """
    refill = {}
    for index, level in enumerate(getattr(model, "hierarchy_levels", [])):
        refill[index] = level.learning_starts
        level.learning_starts = model.num_timesteps + level.learning_starts
        level.uniform_warmup = False
    return refill


def note_resume_without_buffers(model: Any, folder: pathlib.Path, refill_steps: dict[int, int]) -> None:
    """
    Say in the run's results (``<run>.resumes.txt``) that it goes on from empty buffers, and how.

    :param model: the resumed model
    :param folder: the run's checkpoint folder
    :param refill_steps: :func:`start_refill`'s steps per level (empty: no refill)
    """
    refill = max(refill_steps.values(), default=0)
    how = f"; {REFILL_NOTE}{refill} steps before training" if refill else ""
    with resume_note_path(folder).open("a") as handle:
        handle.write(f"{model.num_timesteps}: resumed without replay buffers (a fresh machine){how}\n")
    print(f"{folder.name}: no replay buffers at {buffer_path(folder)}; resuming with empty buffers{how}", flush=True)


def run_seed(job: dict[str, Any]) -> str:
    """
    Train one seed to ``job["steps"]``, resuming from its checkpoint if there is one; refused (with the pid of
    the writer) while another process writes the same run.
    """
    folder, csv_path = run_paths(job["algo"], job["env"], job["seed"], job.get("tag", ""))
    try:
        with run_lock(lock_path(folder), folder.name):
            return train_seed(job, folder, csv_path)
    except RunLockedError as error:
        print(error, flush=True)
        return f"{job['algo']} seed {job['seed']} not started: {error}"


def train_seed(job: dict[str, Any], folder: pathlib.Path, csv_path: pathlib.Path) -> str:
    """:func:`run_seed` once the run's lock is held."""
    import torch as th

    th.set_num_threads(1)
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(JAX_CACHE))  # read when JAX is first imported
    algo, env_id, seed = job["algo"], job["env"], job["seed"]
    csv_path.parent.mkdir(parents=True, exist_ok=True)
    checkpoint = recover_checkpoint(folder)
    if checkpoint is not None:
        record = json.loads(csv_path.with_suffix(".json").read_text())
        warn_if_settings_differ(record, job)
        record_defaults_version(record, folder, csv_path.with_suffix(".json"))
        # The evaluation schedule is part of the run: a resumed run keeps its own.
        job = {**job, "eval_every": record["eval_every"], "eval_episodes": record["eval_episodes"]}
        record_target(record, job["steps"], csv_path.with_suffix(".json"))
        env_kwargs = record.get("env_kwargs", {})
        # Runs recorded before FastSAC existed ran on SB3's SAC.
        model = load_checkpoint(algo, env_id, folder, record.get("learner", "SAC"), env_kwargs)
        if not buffer_path(folder).exists() and model.num_timesteps < job["steps"]:
            note_resume_without_buffers(model, folder, start_refill(model))
        # A model keeps its levels' squashed-critic loss only through its constructor's arguments: restore it.
        set_critic_losses(model, record.get("squashed_critic_loss"))
        set_hindsight_sampling(model, record.get("hindsight_sampling"))
        keep_checkpoint_rows(csv_path, checkpoint)
        rows, elapsed = checkpoint.csv_rows, checkpoint.wall_seconds
    else:
        settings = apply_overrides(load_settings(algo, env_id, job.get("hyperparams")), job.get("overrides", []))
        env_kwargs = job.get("env_kwargs", {})
        recorded_settings = copy.deepcopy(settings)  # SB3 writes into the dicts it is given
        model = make_model(algo, env_id, seed, settings, job.get("learner", "FastSAC"), env_kwargs)
        rows, elapsed = 0, 0.0
        write_csv_atomic(csv_path, CSV_FIELDS + TRAINING_FIELDS, [])
        record = {
            **job,
            "learner": job.get("learner", "FastSAC"),
            "defaults_version": getattr(model, "defaults_version", DEFAULTS_VERSION),
            "command": command_of(job),
            "settings": recorded_settings,
            "squashed_critic_loss": critic_losses(model),
            "hindsight_sampling": hindsight_sampling(model),
        }
        write_atomic(csv_path.with_suffix(".json"), json.dumps(record, default=str) + "\n")
    while model.num_timesteps < job["steps"]:
        chunk = min(job["eval_every"], job["steps"] - model.num_timesteps)
        start = time.time()
        model.learn(chunk, reset_num_timesteps=False)
        elapsed += time.time() - start
        success, mean_return = evaluate(model, env_id, job["eval_episodes"], env_kwargs)
        # The row goes in before the checkpoint that counts it: a kill in between drops it at the resume.
        with csv_path.open("a", newline="") as handle:
            row = [model.num_timesteps, success, mean_return, round(elapsed, 1)]
            csv.writer(handle).writerow(row + training_statistics(model))
        rows += 1
        crash_point("evaluation.row-written")
        save_checkpoint(model, folder, rows, elapsed)
        print(
            f"{env_id} {algo} seed {seed}: {model.num_timesteps} steps, success {success:.2f}, "
            f"return {mean_return:.1f}, {elapsed / 60:.1f} min",
            flush=True,
        )
    return f"{algo} seed {seed} done at {model.num_timesteps} steps"


def learners_of(model: Any) -> list[Any]:
    """The SB3 learners of a model: a hierarchy's levels (lowest first), or the model itself."""
    return list(getattr(model, "levels", [model]))


def critic_losses(model: Any) -> list[str | None]:
    """Per learner, FastSAC's ``squashed_critic_loss`` (``None`` for other classes)."""
    return [getattr(learner, "squashed_critic_loss", None) for learner in learners_of(model)]


def set_critic_losses(model: Any, losses: list[str | None] | None) -> None:
    """
    Give a resumed model's FastSAC learners the squashed-critic loss their run started with.

    :param model: the loaded model
    :param losses: from the run's record; ``None`` for runs recorded before the option existed, which trained
        with the plain gradient (``"mse"``)
    """
    learners = learners_of(model)
    for learner, loss in zip(learners, losses if losses is not None else ["mse"] * len(learners)):
        if loss is not None and hasattr(learner, "squashed_critic_loss"):
            learner.squashed_critic_loss = loss


def hindsight_sampling(model: Any) -> list[dict[str, Any]]:
    """Per learner, how its replay buffer draws hindsight goals (``hindsight_sampling``, ``fractional_time_left``)."""
    records: list[dict[str, Any]] = []
    for learner in learners_of(model):
        buffer = learner.replay_buffer
        sampling = getattr(buffer, "hindsight_sampling", None)
        records.append(
            {
                "hindsight_sampling": sampling.value if sampling is not None else "transition",
                "fractional_time_left": bool(getattr(buffer, "fractional_time_left", False)),
            }
        )
    return records


def recorded_sampling(options: dict[str, Any]) -> str:
    """The ``hindsight_sampling`` a run's record names, also in the boolean form of earlier records."""
    if "hindsight_sampling" in options:
        return str(options["hindsight_sampling"])
    if options.get("stored_copies"):
        return "copies"
    return "pair" if options.get("future_pairs") else "transition"


def set_hindsight_sampling(model: Any, sampling: list[dict[str, Any]] | None) -> None:
    """
    Give a resumed model's buffers the hindsight sampling their run started with (also when the buffers were lost).

    :param model: the loaded model
    :param sampling: from the run's record; ``None`` for runs recorded before the options existed, which sampled
        as SB3 does
    """
    from sb3_hits.buffers import HierarchicalReplayBuffer, hindsight_sampling_from

    learners = learners_of(model)
    for learner, options in zip(learners, sampling if sampling is not None else [{}] * len(learners)):
        buffer = learner.replay_buffer
        if isinstance(buffer, HierarchicalReplayBuffer):
            buffer.hindsight_sampling = hindsight_sampling_from(recorded_sampling(options))
            buffer.fractional_time_left = bool(options.get("fractional_time_left", False))
            buffer.check_sampling_options()


def warn_if_settings_differ(record: dict[str, Any], job: dict[str, Any]) -> None:
    """
    Say so when a resumed run's command asks for other settings than the run started with: they are ignored,
    since the saved model carries its own.

    :param record: the run's json record (written when it started)
    :param job: this command's job
    """
    # Runs recorded before FastSAC existed ran on SB3's SAC and recorded no learner.
    recorded = {
        key: record.get(key, default)
        for key, default in (("learner", "SAC"), ("overrides", []), ("hyperparams", None), ("env_kwargs", {}))
    }
    recorded |= {key: record[key] for key in ("eval_every", "eval_episodes")}
    asked = {
        key: job.get(key, default)
        for key, default in (("learner", "FastSAC"), ("overrides", []), ("hyperparams", None), ("env_kwargs", {}))
    }
    asked |= {key: job[key] for key in ("eval_every", "eval_episodes")}
    for key in recorded:
        if str(recorded[key]) != str(asked[key]):
            print(
                f"{job['algo']} seed {job['seed']}: resuming with the recorded {key} {recorded[key]!r}; this "
                f"command's {asked[key]!r} is ignored (name another variant with --tag to change it)",
                flush=True,
            )


def record_target(record: dict[str, Any], steps: int, record_path: pathlib.Path) -> None:
    """
    A run resumed to more steps: the record (and the command the table lists) names the new target, with the
    settings the run started with.

    :param record: the run's json record
    :param steps: this command's ``--steps``
    :param record_path: where the record is kept
    """
    if steps <= record.get("steps", 0):
        return  # a smaller target trains nothing more: the record keeps the run's own
    record["steps"] = steps
    # Runs recorded before FastSAC existed ran on SB3's SAC and recorded no learner.
    record["command"] = command_of({**record, "learner": record.get("learner", "SAC")})
    write_atomic(record_path, json.dumps(record, default=str) + "\n")


def record_defaults_version(record: dict[str, Any], folder: pathlib.Path, record_path: pathlib.Path) -> None:
    """
    A run recorded before records held the defaults version gets it at its resume, read from its saved model
    (:func:`run_records.defaults_version_of`), so that it stays in its table's section.

    :param record: the run's json record
    :param folder: the run's checkpoint folder
    :param record_path: where the record is kept
    """
    if record.get("defaults_version") is not None:
        return
    record["defaults_version"] = defaults_version_of(record, checkpoint_files(folder) / "model.zip")
    write_atomic(record_path, json.dumps(record, default=str) + "\n")


def command_of(job: dict[str, Any]) -> str:
    """The command line that trains (or resumes) this run."""
    command = (
        f"python benchmarks/reproduce.py run --algo {job['algo']} --env {job['env']} --seeds {job['seed']} "
        f"--steps {job['steps']} --eval-every {job['eval_every']} --eval-episodes {job['eval_episodes']}"
    )
    if job.get("learner", "FastSAC") != "FastSAC":
        command += f" --learner {job['learner']}"
    if job.get("tag"):
        command += f" --tag {job['tag']}"
    command += "".join(f" --set {shlex.quote(override)}" for override in job.get("overrides", []))
    command += "".join(
        f" --env-kwarg {shlex.quote(f'{key}={json.dumps(value)}')}" for key, value in job.get("env_kwargs", {}).items()
    )
    return command + (f" --hyperparams {job['hyperparams']}" if job.get("hyperparams") else "")


def training_statistics(model: Any) -> list[float | str]:
    """
    The :data:`TRAINING_FIELDS` of a model after a chunk of training. The windows are not saved with a model: the
    first row after a resume covers the training since the resume only.

    :param model: a hierarchy or an SB3 learner
    :return: the window means, ``""`` where the model has no such window (SAC+HER's subgoals) or it is empty
    """
    episodes = model.ep_success_buffer
    stats = getattr(getattr(model, "_rollout", None), "stats", None)

    def window_mean(values: Sequence[float] | None) -> float | str:
        return round(float(np.mean(values)), 4) if values else ""

    return [
        window_mean(episodes),
        window_mean(stats.subgoal_achieved) if stats is not None else "",
        window_mean(stats.delta_t) if stats is not None else "",
    ]


def keep_checkpoint_rows(csv_path: pathlib.Path, checkpoint: Checkpoint) -> None:
    """
    Rewrite a resumed run's CSV (atomically) with the evaluation rows its checkpoint counts: a run killed between
    an evaluation and its checkpoint has one more row, or part of one. Rows from before :data:`TRAINING_FIELDS`
    existed keep those columns empty.

    :param csv_path: the run's CSV
    :param checkpoint: the checkpoint the run resumes from
    """
    with csv_path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))[: checkpoint.csv_rows]
    if len(rows) < checkpoint.csv_rows:
        raise ValueError(
            f"{csv_path} has {len(rows)} evaluation rows, its checkpoint at {checkpoint.steps} steps counts "
            f"{checkpoint.csv_rows}: the file was changed by hand. Restore it from git."
        )
    write_csv_atomic(csv_path, CSV_FIELDS + TRAINING_FIELDS, rows)


def read_runs(env_id: str) -> dict[str, dict[int, list[dict[str, float]]]]:
    """All result CSVs of an env, those with a run record: ``{algo: {seed: rows}}``."""
    runs: dict[str, dict[int, list[dict[str, float]]]] = {}
    for path in sorted((RESULTS / env_id).glob("*_seed*.csv")):
        if not path.with_suffix(".json").exists():
            continue  # not a run of this script (e.g. a critic_saturation.py track)
        algo, seed = path.stem.rsplit("_seed", 1)
        # Values missing from a row (columns added later, a half-written last line) read as NaN.
        rows = [
            {key: float(value) if value not in ("", None) else float("nan") for key, value in row.items() if key}
            for row in csv.DictReader(path.open())
        ]
        if rows:
            runs.setdefault(algo, {})[int(seed)] = rows
    return runs


def run_record(env_id: str, run: str) -> dict[str, Any]:
    """
    A run's JSON record.

    :param env_id: the run's env
    :param run: the run's name with its seed, e.g. ``hits-jax_seed0``
    :return: the record (empty if the run has none)
    """
    path = RESULTS / env_id / f"{run}.json"
    return json.loads(path.read_text()) if path.exists() else {}


def run_model_zip(env_id: str, run: str) -> pathlib.Path | None:
    """A run's current saved model (``None`` for a run without a checkpoint folder)."""
    folder = RESULTS / env_id / "checkpoints" / run
    return checkpoint_files(folder) / "model.zip" if folder.exists() else None


def split_by_defaults(
    env_id: str, runs: Mapping[str, dict[int, list[dict[str, float]]]]
) -> tuple[dict[str, dict[int, list[dict[str, float]]]], dict[str, dict[int, list[dict[str, float]]]]]:
    """
    An env's runs made on the current defaults and those made on earlier ones (a seed on its own: a run whose
    seeds were started on different versions shows in both).

    :param env_id: the env
    :param runs: ``{run name without seed: {seed: rows}}`` (:func:`read_runs`)
    :return: the current runs and the earlier ones, in the same form
    """
    current: dict[str, dict[int, list[dict[str, float]]]] = {}
    history: dict[str, dict[int, list[dict[str, float]]]] = {}
    for name, seeds in runs.items():
        for seed, rows in seeds.items():
            run = f"{name}_seed{seed}"
            on_current = on_current_defaults(run_record(env_id, run), run_model_zip(env_id, run))
            (current if on_current else history).setdefault(name, {})[seed] = rows
    return current, history


def entry_settings_today(record: Mapping[str, Any]) -> dict[str, Any] | None:
    """
    The settings a run's command would give a new run today: its hyperparameter file's entry with its overrides.

    :param record: the run's JSON record
    :return: the settings, ``None`` when they cannot be built (the entry or the file is gone)
    """
    try:
        hyperparams = pathlib.Path(record["hyperparams"]) if record.get("hyperparams") else None
        return apply_overrides(load_settings(record["algo"], record["env"], hyperparams), record.get("overrides") or [])
    except (KeyError, FileNotFoundError, ValueError):
        return None


def run_labels(env_id: str, name: str, seeds: Mapping[int, Any], compare_entry: bool = True) -> tuple[str, str, str]:
    """
    What a table row names about how a run was made, from its seeds' records.

    :param env_id: the env
    :param name: the run's name without seed
    :param seeds: the run's seeds (keys are used)
    :param compare_entry: say so where the hyperparameter file's entry has changed since the run started
    :return: the learner(s), the settings (``defaults`` or the flags) and the command (its seeds merged)
    """
    records = {seed: run_record(env_id, f"{name}_seed{seed}") for seed in seeds}
    learners = dict.fromkeys(learner_label(record) for record in records.values())
    settings = dict.fromkeys(
        settings_label(record, entry_settings_today(record) if compare_entry else None)
        + (entry_note(record) if compare_entry else "")
        + (version_note(record, run_model_zip(env_id, f"{name}_seed{seed}")) if compare_entry else "")
        for seed, record in records.items()
    )
    command = merged_command({seed: record.get("command", "?") for seed, record in records.items()})
    return ", ".join(learners), "; ".join(settings), command


def entry_note(record: Mapping[str, Any]) -> str:
    """For a run whose flags set what its hyperparameter file's entry holds today, says so (it runs as a new one)."""
    return " (today's entry)" if settings_flags(record) and on_entry_settings(record) else ""


def version_note(record: Mapping[str, Any], model_zip: pathlib.Path | None) -> str:
    """
    For a run on the current defaults made on an earlier version (its settings fix the changes since), says so.

    :param record: the run's JSON record
    :param model_zip: its current saved model
    :return: e.g. `` (made on defaults version 2; its settings fix the changes since)``, else ``""``
    """
    version = defaults_version_of(record, model_zip)
    if version >= DEFAULTS_VERSION:
        return ""
    return f" (made on defaults version {version}; its settings fix the changes since)"


def table_row(
    env_id: str, name: str, seeds: dict[int, list[dict[str, float]]], metric: str, compare_entry: bool = True
) -> str:
    """
    One row of an env's table: a run's seeds summarised beside the paper's value, with how the run was made.

    :param env_id: the env
    :param name: the run's name without seed (``hits``, ``hits-jax``)
    :param seeds: ``{seed: evaluation rows}``
    :param metric: ``success_rate`` or ``mean_return``
    :param compare_entry: see :func:`run_labels`
    """
    finished, steps, mean, std = finished_mean_curve(env_id, name, seeds, metric)
    over = f" ({len(finished)} finished seeds)" if len(finished) < len(seeds) else ""
    reached = ", ".join(f"{int(rows[-1]['steps']):,}" for rows in seeds.values())
    first = ", ".join(first_success(rows) for rows in seeds.values())
    per_1e5 = ", ".join(f"{rows[-1]['wall_seconds'] / rows[-1]['steps'] * 1e5 / 60:.1f}" for rows in seeds.values())
    recent = ", ".join(f"{np.mean([row[metric] for row in rows[-5:]]):.3f}" for rows in seeds.values())
    paper_steps, paper_values = PAPER.get(env_id, (None, {}))
    base_algo = name.split("-")[0]
    paper = f"{paper_values[base_algo]} at {paper_steps:.1e}" if base_algo in paper_values else "–"
    # SPEC gives one runtime per env, for the paper's method: shown on HiTS's rows only.
    known = base_algo == "hits" and env_id in PAPER_MINUTES_PER_1E5
    original = f"{PAPER_MINUTES_PER_1E5[env_id]:.1f} min" if known else "–"
    learners, settings, command = run_labels(env_id, name, seeds, compare_entry)
    return (
        f"| {name} | {learners} | {settings} | {len(seeds)} | {reached} | {first} "
        f"| {mean[-1]:.3f} ± {std[-1]:.3f} at {int(steps[-1]):,}{over} | {recent} | {paper} | {per_1e5} min "
        f"| {original} | `{command}` |"
    )


TABLE_HEADER = [
    "| run | learner | settings | seeds | steps reached (per seed) | first success (per seed) | mean ± std at the last "
    "common evaluation | mean of each seed's last 5 evaluations | paper | wall-clock per 1e5 steps (per seed) "
    "| the original's | command |",
    "|---|---|---|---|---|---|---|---|---|---|---|---|",
]


def table_section(
    env_id: str, runs: Mapping[str, dict[int, list[dict[str, float]]]], metric: str, compare_entry: bool = True
) -> list[str]:
    """The header and rows of a table of runs (by run name); ``compare_entry``: see :func:`run_labels`."""
    rows = [table_row(env_id, name, seeds, metric, compare_entry) for name, seeds in sorted(runs.items())]
    return TABLE_HEADER + rows


def report(env_id: str) -> None:
    """
    Write ``benchmarks/results/<env>/curves.png``, ``seeds.png``, ``subgoals.png`` and ``table.md`` from the runs'
    CSVs: the runs on the current defaults first, those on earlier defaults in a history section (dashed in
    ``curves.png``).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = read_runs(env_id)
    if not runs:
        raise SystemExit(f"No runs under {RESULTS / env_id}.")
    metric = "mean_return" if env_id in RETURN_ENVS else "success_rate"
    plot_seeds(env_id, runs, metric)
    plot_subgoal_achievement(env_id, runs)
    current, history = split_by_defaults(env_id, runs)
    figure, axis = plt.subplots(figsize=(6.5, 4))
    for section, style, note in ((current, "-", ""), (history, "--", ", earlier defaults")):
        for name, seeds in sorted(section.items()):
            finished, steps, mean, std = finished_mean_curve(env_id, name, seeds, metric)
            (line,) = axis.plot(steps, mean, ls=style, label=f"{name} ({len(finished)} seeds{note})")
            axis.fill_between(steps, mean - std, mean + std, color=line.get_color(), alpha=0.2 if not note else 0.08)
    table = [
        f"# {env_id}: {metric.replace('_', ' ')} of the deterministic policies",
        "",
        f"## On the current defaults (version {DEFAULTS_VERSION})",
        "",
        *(table_section(env_id, current, metric) if current else ["No run on the current defaults yet."]),
    ]
    if history:
        table += [
            "",
            "## History (earlier defaults)",
            "",
            f"Runs made before the algorithms' defaults reached version {DEFAULTS_VERSION}"
            " (`sb3_hits.common.DEFAULTS_VERSION` says what changed):",
            "their `defaults` are those of their time, so they do not compare with the runs above.",
            "",
            *table_section(env_id, history, metric, compare_entry=False),
        ]
    table += [
        "",
        "Settings: `defaults` is the hyperparameter file's entry (`rl_zoo_hyperparams/<algo>.yml`) as it was when",
        'the run started, else the flags that changed it; "the yml entry has changed since" marks runs on the',
        "current defaults whose entry differs today. Each command is resumable (started again, it continues from",
        f"its last checkpoint); then `python benchmarks/reproduce.py report --env {env_id}`.",
    ]
    if env_id in PAPER_MINUTES_PER_1E5:
        table += [
            "",
            "The original's wall-clock: the paper's runtime per seed on one Xeon 8360Y core (SPEC §4, given per env",
            "without naming the algorithm; shown on the HiTS rows); here one core of this 2-core machine per run,",
            "often beside other runs.",
        ]
    table += resume_notes(env_id)
    save_curves(figure, axis, metric, env_id, RESULTS / env_id / "curves.png")
    write_table(table, RESULTS / env_id / "table.md")


def resume_notes(env_id: str) -> list[str]:
    """Table lines naming the runs that resumed without their replay buffers (from ``<run>.resumes.txt``)."""
    notes = sorted((RESULTS / env_id).glob(f"*{RESUME_NOTE_SUFFIX}"))
    if not notes:
        return []
    lines = [
        "",
        "Resumed without their replay buffers (the model and RNG states kept, the buffers refilled from empty):",
    ]
    for note in notes:
        # A resume killed before its first checkpoint noted itself, and its next try does again: counted once.
        resumes = sorted({parse_resume_line(line) for line in note.read_text().splitlines() if line.strip()})
        run = note.name.removesuffix(RESUME_NOTE_SUFFIX)
        lines.append(f"- `{run}` at {'; '.join(f'{step:,} steps{how}' for step, how in resumes)}")
    return lines


def parse_resume_line(line: str) -> tuple[int, str]:
    """
    One line of ``<run>.resumes.txt`` (:func:`note_resume_without_buffers`) as the table gives it.

    :param line: ``<steps>: resumed without replay buffers ...``
    :return: the steps, and for a refill before training how long it was (``""`` without one)
    """
    steps, _, text = line.partition(":")
    refill = text.partition(REFILL_NOTE)[2].split(" ")[0]
    return int(steps), f" (refilled for {int(refill):,} steps before training)" if refill else ""


def first_success(rows: list[dict[str, float]]) -> str:
    """The steps of a run's first evaluation with a success (``–`` if none): when a hard task was first solved."""
    solved = [row["steps"] for row in rows if row["success_rate"] > 0]
    return f"{int(solved[0]):,}" if solved else "–"


def save_curves(figure: Any, axis: Any, metric: str, title: str, path: pathlib.Path) -> None:
    """Label a learning-curve axis (env steps against ``metric``), save its figure to ``path`` and close it."""
    import matplotlib.pyplot as plt

    axis.set(xlabel="env steps", ylabel=metric.replace("_", " "), title=title)
    axis.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
    axis.grid(alpha=0.3)
    axis.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def write_table(lines: list[str], path: pathlib.Path) -> None:
    """Write a markdown table to ``path`` and print it."""
    path.write_text("\n".join([*lines, ""]))
    print("\n".join(lines))


def mean_curve(seeds: Mapping[Any, list[dict[str, float]]], metric: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Mean and std over seeds of ``metric`` at the evaluation steps every seed has.

    :param seeds: ``{seed: evaluation rows}`` of one algorithm
    :param metric: ``success_rate`` or ``mean_return``
    :return: steps, mean, std
    """
    by_step = [{int(row["steps"]): row[metric] for row in rows} for rows in seeds.values()]
    steps = np.array(sorted(set.intersection(*(set(values) for values in by_step))))
    if len(steps) == 0:
        raise ValueError("These runs share no evaluation step: their evaluation schedules differ.")
    values = np.array([[run[step] for step in steps] for run in by_step])
    return steps, values.mean(axis=0), values.std(axis=0)


def finished_seeds(env_id: str, name: str, seeds: Mapping[int, list[dict[str, float]]]) -> dict[int, Any]:
    """
    The seeds a run's mean is taken over: those that reached their target steps once one has (a seed still
    training would cut the mean short at its last evaluation), else all of them.

    :param env_id: the env
    :param name: the run's name without seed
    :param seeds: ``{seed: evaluation rows}``
    """
    finished = {
        seed: rows
        for seed, rows in seeds.items()
        if int(rows[-1]["steps"]) >= int(run_record(env_id, f"{name}_seed{seed}").get("steps", np.inf))
    }
    return finished or dict(seeds)


def finished_mean_curve(
    env_id: str, name: str, seeds: Mapping[int, list[dict[str, float]]], metric: str
) -> tuple[dict[int, Any], np.ndarray, np.ndarray, np.ndarray]:
    """
    A run's mean curve as tables and plots show it: :func:`mean_curve` over its :func:`finished_seeds`.

    :param env_id: the env
    :param name: the run's name without seed
    :param seeds: ``{seed: evaluation rows}``
    :param metric: ``success_rate`` or ``mean_return``
    :return: the seeds the mean is over, steps, mean, std
    """
    finished = finished_seeds(env_id, name, seeds)
    return (finished, *mean_curve(finished, metric))


def overview_runs(
    env_id: str,
    current: Mapping[str, dict[int, list[dict[str, float]]]],
    history: Mapping[str, dict[int, list[dict[str, float]]]],
    flagged: set[str],
) -> list[tuple[str, str, dict[int, list[dict[str, float]]], bool]]:
    """
    The runs of an env that the overview draws, per algorithm: its runs on the current defaults and the
    hyperparameter file's settings (every learner); where it has none, the earlier runs the README's Status table
    reported (:data:`OVERVIEW_TAGS`, else the untagged ones).

    :param env_id: the env
    :param current: the runs on the current defaults (:func:`split_by_defaults`)
    :param history: the runs on earlier defaults
    :param flagged: names of runs whose settings are not the file's (``--set``, ``--env-kwarg``, ``--hyperparams``)
    :return: ``(run name, algorithm, seeds, on the current defaults)`` per drawn run, by algorithm
    """
    drawn = []
    for algo in OVERVIEW_ALGOS:
        names = sorted(name for name in current if name.split("-")[0] == algo and name not in flagged)
        if names:
            drawn += [(name, algo, current[name], True) for name in names]
            continue
        for tag in OVERVIEW_TAGS.get(env_id, {}).get(algo, [""]):
            name = f"{algo}-{tag}" if tag else algo
            if name in history:
                drawn.append((name, algo, history[name], False))
    return drawn


def flagged_runs(env_id: str, runs: Mapping[str, dict[int, Any]]) -> set[str]:
    """
    The names of an env's runs with a seed not on the hyperparameter file's settings of today: flags that make
    settings other than the entry's, an entry that has changed since, env keyword arguments or another file.
    """
    return {
        name
        for name, seeds in runs.items()
        if not all(on_entry_settings(run_record(env_id, f"{name}_seed{seed}")) for seed in seeds)
    }


def on_entry_settings(record: Mapping[str, Any]) -> bool:
    """
    Whether a run ran on its hyperparameter file's entry as it is today: its recorded settings are the entry's
    (whether given by flags or not); a record without settings counts when it names no flags.

    :param record: the run's JSON record
    """
    if record.get("env_kwargs") or record.get("hyperparams"):
        return False
    if record.get("settings") is None:
        return not settings_flags(record)
    entry = entry_settings_today({**record, "overrides": []})
    return entry is not None and as_recorded_json(record["settings"]) == as_recorded_json(entry)


def overview() -> None:
    """
    Write ``benchmarks/results/overview.png``: one panel per env of the paper (:data:`OVERVIEW_ENVS`), its
    runs per :func:`overview_runs` (those on earlier defaults dashed and labelled so), the paper's values as
    dotted lines and, where an algorithm or the whole panel has no run yet, a note that says so.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    n_columns = 4
    n_rows = -(-(len(OVERVIEW_ENVS) + 1) // n_columns)  # one more panel for the key
    figure, axes = plt.subplots(n_rows, n_columns, figsize=(4.4 * n_columns, 3.5 * n_rows), squeeze=False)
    for axis, env_id in zip(axes.flat, OVERVIEW_ENVS):
        runs = read_runs(env_id)
        current, history = split_by_defaults(env_id, runs)
        draw_overview_panel(axis, env_id, overview_runs(env_id, current, history, flagged_runs(env_id, runs)))
    key = axes.flat[len(OVERVIEW_ENVS)]
    handles = [Line2D([], [], color=color, label=ALGO_LABELS[algo]) for algo, color in OVERVIEW_ALGOS.items()]
    handles += [
        Line2D([], [], color="gray", ls="-", label=f"current defaults (version {DEFAULTS_VERSION})"),
        Line2D([], [], color="gray", ls="--", label="earlier defaults (history)"),
        Line2D([], [], color="gray", ls=":", label="the paper's value"),
    ]
    key.legend(handles=handles, loc="center", frameon=False, title="mean ± std over seeds (n)")
    key.axis("off")
    for axis in axes.flat[len(OVERVIEW_ENVS) + 1 :]:
        axis.set_visible(False)
    figure.tight_layout()
    figure.savefig(RESULTS / "overview.png", dpi=110)
    plt.close(figure)
    print(f"wrote {RESULTS / 'overview.png'} ({', '.join(OVERVIEW_ENVS)})")


def draw_overview_panel(
    axis: Any, env_id: str, drawn: list[tuple[str, str, dict[int, list[dict[str, float]]], bool]]
) -> None:
    """
    One env's panel of the overview.

    :param axis: the panel
    :param env_id: the env
    :param drawn: :func:`overview_runs`'s runs
    """
    metric = "mean_return" if env_id in RETURN_ENVS else "success_rate"
    paper_steps, paper_values = PAPER[env_id]
    lines_of_algo: dict[str, int] = {}
    for name, algo, seeds, on_current in drawn:
        # Earlier defaults are dashed; an algorithm's further runs get darker, then lighter shades of its colour.
        color = shade(OVERVIEW_ALGOS[algo], lines_of_algo.get(algo, 0))
        lines_of_algo[algo] = lines_of_algo.get(algo, 0) + 1
        finished, steps, mean, std = finished_mean_curve(env_id, name, seeds, metric)
        label = f"{name} ({len(finished)}{'' if on_current else ', earlier defaults'})"
        axis.plot(steps, mean, color=color, ls="-" if on_current else "--", label=label)
        axis.fill_between(steps, mean - std, mean + std, color=color, alpha=0.15 if on_current else 0.06)
    for algo, value in paper_values.items():
        axis.axhline(value, color=OVERVIEW_ALGOS[algo], ls=":", lw=1.2)
    missing = [ALGO_LABELS[algo] for algo in OVERVIEW_PANEL_ALGOS if algo not in lines_of_algo]
    if not drawn:
        no_run = {"facecolor": "white", "edgecolor": "none"}
        axis.text(0.5, 0.5, "no run yet", transform=axis.transAxes, ha="center", va="center", fontsize=13, bbox=no_run)
        axis.set_xlim(0, paper_steps)
    elif missing:
        axis.text(0.98, 0.02, f"no run yet: {', '.join(missing)}", transform=axis.transAxes, ha="right", fontsize=7)
    axis.set(title=f"{env_id} (dotted: paper at {paper_steps:.2g})", xlabel="env steps")
    axis.set_ylabel(metric.replace("_", " "))
    axis.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
    axis.grid(alpha=0.3)
    if drawn:
        axis.legend(fontsize=6.5, loc="best")


def shade(color: str, index: int) -> tuple[float, float, float]:
    """
    The ``index``-th shade of a colour: itself, then darker, then lighter (cycling), for an algorithm's runs.

    :param color: a matplotlib colour
    :param index: the run's place among its algorithm's runs in a panel
    :return: RGB
    """
    from matplotlib.colors import to_rgb

    rgb = np.array(to_rgb(color))
    towards, weight = [(rgb, 0.0), (np.zeros(3), 0.4), (np.ones(3), 0.45)][index % 3]
    red, green, blue = (1 - weight) * rgb + weight * towards
    return float(red), float(green), float(blue)


def runs_by_learner(
    env_id: str, algo: str, tags: list[str] | None = None
) -> dict[str, dict[str, list[dict[str, float]]]]:
    """
    The runs of ``algo`` on an env that kept the hyperparameter file's settings, grouped by learner.

    :param env_id: the env
    :param algo: ``hits``, ``hac``, ``hac_time`` or ``sac``
    :param tags: the run tags to take (``""`` for untagged runs); default every tag
    :return: ``{learner: {run name: evaluation rows}}``
    """
    groups: dict[str, dict[str, list[dict[str, float]]]] = {}
    for name, seeds in read_runs(env_id).items():
        base, _, tag = name.partition("-")
        if base != algo or (tags is not None and tag not in tags):
            continue
        for seed, rows in seeds.items():
            record_path = RESULTS / env_id / f"{name}_seed{seed}.json"
            if not record_path.exists():
                print(f"{name}_seed{seed}: no record beside its CSV, left out", flush=True)
                continue
            record = json.loads(record_path.read_text())
            if record.get("overrides") or record.get("hyperparams"):
                continue  # other hyperparameters: not a comparison of learners
            groups.setdefault(record.get("learner", "SAC"), {})[f"{name}_seed{seed}"] = rows
    return groups


def compare_learners(env_id: str, algo: str, tags: list[str] | None = None) -> None:
    """
    Write ``<env>/learners.png`` and ``learners.md``: the same algorithm and settings trained with FastSAC and with
    SB3's SAC, mean ± std over runs and each run, so that a difference can be read against the seed noise.

    :param env_id: the env
    :param algo: ``hits``, ``hac``, ``hac_time`` or ``sac``
    :param tags: the run tags to take (``""`` for untagged runs); default every tag without overrides
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = runs_by_learner(env_id, algo, tags)
    if len(groups) < 2:
        raise SystemExit(f"{algo} on {env_id} has runs with {sorted(groups) or 'no'} learner(s): need two to compare.")
    metric = "mean_return" if env_id in RETURN_ENVS else "success_rate"
    every_run = [rows for runs in groups.values() for rows in runs.values()]
    common_steps = set.intersection(*({int(row["steps"]) for row in rows} for rows in every_run))
    if not common_steps:
        raise SystemExit(f"The {algo} runs on {env_id} share no evaluation step: their schedules differ.")
    figure, axis = plt.subplots(figsize=(6.5, 4))
    table = [
        f"# {env_id}, {algo}: FastSAC against SB3's SAC ({metric.replace('_', ' ')}, deterministic policies)",
        "",
        "Same hyperparameter file, only the levels' learner differs. Produced by "
        f"`python benchmarks/reproduce.py learners --env {env_id} --algo {algo}` from the runs below.",
        "",
        "| learner | runs | steps reached | mean ± std over runs at the last evaluation all runs reached | "
        "each run's mean over the evaluations all runs have | mean ± std of those |",
        "|---|---|---|---|---|---|",
    ]
    for (learner, runs), color in zip(sorted(groups.items()), ("tab:blue", "tab:red", "tab:green")):
        steps, mean, std = mean_curve(runs, metric)
        axis.plot(steps, mean, color=color, label=f"{learner} ({len(runs)} runs)")
        axis.fill_between(steps, mean - std, mean + std, color=color, alpha=0.15)
        for rows in runs.values():
            axis.plot([row["steps"] for row in rows], [row[metric] for row in rows], color=color, lw=0.6, alpha=0.5)
        # The table compares the learners over the steps every run of both has reached.
        shared = {name: [row for row in rows if int(row["steps"]) in common_steps] for name, rows in runs.items()}
        shared_steps, shared_mean, shared_std = mean_curve(shared, metric)
        run_means = [float(np.mean([row[metric] for row in rows])) for rows in shared.values()]
        reached = ", ".join(f"{int(rows[-1]['steps']):,}" for rows in runs.values())
        per_run = ", ".join(f"{value:.3f}" for value in run_means)
        table.append(
            f"| {learner} | {', '.join(runs)} | {reached} "
            f"| {shared_mean[-1]:.3f} ± {shared_std[-1]:.3f} at {int(shared_steps[-1]):,} "
            f"| {per_run} | {np.mean(run_means):.3f} ± {np.std(run_means):.3f} |"
        )
    save_curves(figure, axis, metric, f"{env_id}: {algo}, FastSAC vs SB3 SAC", RESULTS / env_id / "learners.png")
    write_table(table, RESULTS / env_id / "learners.md")


def plot_subgoal_achievement(env_id: str, runs: dict[str, dict[int, list[dict[str, float]]]]) -> None:
    """
    Write ``<env>/subgoals.png``: each hierarchy seed's share of subgoals achieved in training, over the rows that
    logged it (none if no run did).

    :param env_id: the env whose runs these are
    :param runs: ``{algo: {seed: evaluation rows}}``
    """
    with_rows: dict[str, dict[int, list[dict[str, float]]]] = {}
    for algo, seeds in runs.items():
        for seed, rows in seeds.items():
            kept = [row for row in rows if np.isfinite(row.get("subgoal_achievement_rate", np.nan))]
            if kept:
                with_rows.setdefault(algo, {})[seed] = kept
    if with_rows:
        plot_seeds(env_id, with_rows, "subgoal_achievement_rate", "subgoals.png", "subgoals achieved in training")


def plot_seeds(
    env_id: str,
    runs: dict[str, dict[int, list[dict[str, float]]]],
    metric: str,
    file_name: str = "seeds.png",
    title: str = "individual seeds",
) -> None:
    """
    Write ``<env>/<file_name>``: one panel per algorithm with each seed's curve (the paper's Fig. S2 for Platforms).

    :param env_id: the env whose runs these are
    :param runs: ``{algo: {seed: evaluation rows}}``
    :param metric: the CSV column to plot (``success_rate``, ``mean_return``, a training column)
    :param file_name: the figure's file in the env's results folder
    :param title: what the figure shows, after the env id
    """
    import matplotlib.pyplot as plt

    # At most three panels a row, all on the same axes, so runs of different lengths compare at a glance.
    n_columns = min(3, len(runs))
    n_rows = -(-len(runs) // n_columns)
    figure, axes = plt.subplots(
        n_rows, n_columns, figsize=(4.4 * n_columns, 3.2 * n_rows), sharex=True, sharey=True, squeeze=False
    )
    for axis, (algo, seeds) in zip(axes.flat, sorted(runs.items())):
        for seed, rows in sorted(seeds.items()):
            axis.plot([row["steps"] for row in rows], [row[metric] for row in rows], label=f"seed {seed}", lw=1)
        axis.set_title(algo)
        axis.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
        axis.grid(alpha=0.3)
        axis.legend(fontsize=7)
    for axis in axes.flat[len(runs) :]:
        axis.set_visible(False)
    for axis in axes[:, 0]:
        axis.set_ylabel(metric.replace("_", " "))
    for column in range(n_columns):
        # The lowest visible panel of each column carries the x label (hidden panels take their tick labels along).
        visible = [axes[row, column] for row in range(n_rows) if axes[row, column].get_visible()]
        visible[-1].set_xlabel("env steps")
        visible[-1].xaxis.set_tick_params(labelbottom=True)
    figure.suptitle(f"{env_id}: {title}")
    figure.tight_layout()
    figure.savefig(RESULTS / env_id / file_name, dpi=110)
    plt.close(figure)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", help="train (or resume) seeds")
    run.add_argument("--algo", required=True, choices=["hits", "hac", "hac_time", "sac"])
    run.add_argument("--env", required=True)
    run.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    run.add_argument("--steps", type=int, required=True)
    run.add_argument("--eval-every", type=int, default=10_000)
    run.add_argument("--eval-episodes", type=int, default=10)
    run.add_argument("--workers", type=int, default=2)
    run.add_argument("--hyperparams", type=pathlib.Path, default=None)
    run.add_argument(
        "--learner",
        choices=LEARNER_NAMES,
        default="FastSAC",
        help="every level's learner (new runs only): FastSAC, SB3's SAC or jax (JaxSAC, pip install 'sb3-hits[jax]')",
    )
    run.add_argument("--tag", default="", help="name suffix: runs are <algo>-<tag>_seed<k>")
    run.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one hyperparameter (dotted keys for nested ones); needs --tag",
    )
    run.add_argument(
        "--env-kwarg",
        dest="env_kwargs",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="one keyword argument of the env's constructor (a YAML value); needs --tag",
    )
    summary = commands.add_parser("report", help="plot and tabulate an env's runs")
    summary.add_argument("--env", required=True)
    commands.add_parser("overview", help="one figure with a panel per env (main runs, the paper's values)")
    learners = commands.add_parser("learners", help="compare an algorithm's runs trained with FastSAC and SB3 SAC")
    learners.add_argument("--env", required=True)
    learners.add_argument("--algo", default="hits", choices=["hits", "hac", "hac_time", "sac"])
    learners.add_argument(
        "--tags", nargs="+", default=None, help="run tags to compare ('' for untagged runs; default: all)"
    )
    args = parser.parse_args()
    if args.command == "learners":
        compare_learners(args.env, args.algo, args.tags)
        return
    if args.command == "report":
        report(args.env)
        return
    if args.command == "overview":
        overview()
        return
    if args.overrides and not args.tag:
        parser.error("--set changes the hyperparameters: name the variant with --tag (not mixed with the defaults)")
    if args.env_kwargs and not args.tag:
        parser.error("--env-kwarg changes the env: name the variant with --tag (not mixed with the defaults)")
    try:
        env_kwargs = parse_env_kwargs(args.env_kwargs)
        if env_kwargs:  # a bad keyword fails here, not in a worker
            make_env(args.env, env_kwargs).close()
    except (ValueError, TypeError) as error:
        parser.error(f"--env-kwarg: {error}")
    if args.overrides:  # a bad override fails here, not in a worker
        apply_overrides(load_settings(args.algo, args.env, args.hyperparams), args.overrides)
    jobs = [
        {
            "algo": args.algo,
            "env": args.env,
            "seed": seed,
            "steps": args.steps,
            "eval_every": args.eval_every,
            "eval_episodes": args.eval_episodes,
            "hyperparams": args.hyperparams,
            "learner": args.learner,
            "tag": args.tag,
            "overrides": args.overrides,
            **({"env_kwargs": env_kwargs} if env_kwargs else {}),
        }
        for seed in args.seeds
    ]
    print(json.dumps({key: str(value) for key, value in vars(args).items()}))
    # Workers end with this process (a kill -9 of it too): none goes on writing beside a later resume.
    context = multiprocessing.get_context("spawn")
    workers = min(args.workers, len(jobs))
    with context.Pool(workers, end_with_parent, (os.getpid(),), maxtasksperchild=1) as pool:
        for message in pool.imap_unordered(run_seed, jobs):
            print(message, flush=True)
        # Let the workers end on their own: the exit's terminate() can wait forever on a pool that replaces each
        # worker after its task (seen after a run's last seed).
        pool.close()
        pool.join()


if __name__ == "__main__":
    main()
