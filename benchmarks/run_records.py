"""
What a reproduction run's JSON record says about how it was made: the algorithms' defaults version, the learner,
the settings (the hyperparameter file's or the flags that changed them) and the command, as the results tables
name them.

A record written by ``reproduce.py run`` holds ``defaults_version`` (:data:`sb3_hits.common.DEFAULTS_VERSION` when
the run started) and ``learner``. Records written before the version was recorded are read as the version their
hierarchy's saved model carries (HiTS and HAC save it), and SAC+HER's as version 2 if it drew hindsight goals as
stored copies (the baseline's buffer since version 2), else as version 1. A run made on an earlier version counts
as one on the current defaults where its own settings fix everything the versions since changed (HiTS runs whose
entry sets the gradient steps and the subgoal budget, for version 3).
"""

from __future__ import annotations

import json
import pathlib
import re
import shlex
import zipfile
from collections.abc import Callable, Mapping
from typing import Any

from sb3_hits.common import DEFAULTS_VERSION

# The version from which SAC+HER draws hindsight goals as stored copies (its records name that draw).
SAC_HER_COPIES_VERSION = 2
# How the tables name a record's learner (records from before FastSAC existed name none: SB3's SAC).
LEARNER_LABELS = {"FastSAC": "FastSAC (torch)", "SAC": "SB3 SAC (torch)", "jax": "JaxSAC (JAX)"}
DEFAULT_SETTINGS = "defaults"


def saved_defaults_version(model_zip: pathlib.Path) -> int | None:
    """
    The defaults version a saved hierarchy carries (read from the zip's data, without loading the model).

    :param model_zip: a saved model
    :return: the version, ``None`` for a model without one (SAC+HER, hierarchies saved before versions existed)
    """
    if not model_zip.exists():
        return None
    with zipfile.ZipFile(model_zip) as archive:
        version = json.loads(archive.read("data")).get("defaults_version")
    return None if version is None else int(version)


def defaults_version_of(record: Mapping[str, Any], model_zip: pathlib.Path | None = None) -> int:
    """
    The algorithms' defaults version a run was made on.

    :param record: the run's JSON record
    :param model_zip: the run's current saved model, read when the record predates ``defaults_version``
    :return: the recorded version; else the saved model's; else for SAC+HER 2 if it drew stored copies; else 1
    """
    if record.get("defaults_version") is not None:
        return int(record["defaults_version"])
    saved = saved_defaults_version(model_zip) if model_zip is not None else None
    if saved is not None:
        return saved
    sampling = record.get("hindsight_sampling") or [{}]
    if record.get("algo") == "sac" and sampling[0].get("hindsight_sampling") == "copies":
        return SAC_HER_COPIES_VERSION
    return 1


def sets_hits_schedule(algo: str, settings: Mapping[str, Any]) -> bool:
    """
    Whether a run's settings fix what defaults version 3 changed: HiTS's gradient steps per env step at each level
    (1 before, 0.5 since) and its subgoal budget (10 before, none since). HAC and SAC+HER did not change.

    :param algo: the run's algorithm
    :param settings: the run's recorded settings
    """
    if algo != "hits":
        return True
    shared = settings.get("learner_kwargs") or {}
    levels = [settings.get("low_kwargs") or {}, settings.get("high_kwargs") or {}]
    gradient_steps_set = all("gradient_steps" in level or "gradient_steps" in shared for level in levels)
    return gradient_steps_set and "subgoal_budget" in settings


def sets_hits_copies_draw(algo: str, settings: Mapping[str, Any]) -> bool:
    """
    Whether a run's settings fix what defaults version 2 changed for it: HiTS's higher level draws its batches as
    stored copies since (SB3's draw before). HAC's version 2 changes (γ, penalty, hindsight goals) and SAC+HER's
    draw are not fixed by any run's settings.

    :param algo: the run's algorithm
    :param settings: the run's recorded settings
    """
    high = settings.get("high_kwargs") or {}
    return algo == "hits" and (high.get("hindsight_sampling") == "copies" or high.get("stored_copies") is True)


# Per defaults version, whether a run's own settings fix all that version changed (``(algo, settings) -> bool``);
# a version missing here changed what no setting fixes.
FIXED_BY_SETTINGS: dict[int, Callable[[str, Mapping[str, Any]], bool]] = {
    2: sets_hits_copies_draw,
    3: sets_hits_schedule,
}


def is_current(version: int, algo: str = "", settings: Mapping[str, Any] | None = None) -> bool:
    """
    Whether a run made on defaults ``version`` runs as a new one on the current defaults would: it was made on
    them, or its settings fix every change since (:data:`FIXED_BY_SETTINGS`).

    :param version: the run's defaults version (:func:`defaults_version_of`)
    :param algo: the run's algorithm
    :param settings: the run's recorded settings (``None``: not recorded, only the version counts)
    """
    if version >= DEFAULTS_VERSION:
        return True
    if settings is None:
        return False
    later = range(version + 1, DEFAULTS_VERSION + 1)
    return all(
        later_version in FIXED_BY_SETTINGS and FIXED_BY_SETTINGS[later_version](algo, settings)
        for later_version in later
    )


def on_current_defaults(record: Mapping[str, Any], model_zip: pathlib.Path | None = None) -> bool:
    """
    Whether a run belongs with the runs on the current defaults (:func:`is_current` of its version and settings).

    :param record: the run's JSON record
    :param model_zip: the run's current saved model (see :func:`defaults_version_of`)
    """
    return is_current(defaults_version_of(record, model_zip), str(record.get("algo", "")), record.get("settings"))


def learner_label(record: Mapping[str, Any]) -> str:
    """The learner of a run's levels as the tables name it (records without one ran on SB3's SAC)."""
    learner = str(record.get("learner", "SAC"))
    return LEARNER_LABELS.get(learner, learner)


def settings_flags(record: Mapping[str, Any]) -> list[str]:
    """
    The flags of a run's command that changed the hyperparameter file's settings or the env's.

    :param record: the run's JSON record
    :return: e.g. ``["--set high_kwargs.ent_coef=0.3"]``; empty for a run on the file's settings
    """
    flags = [f"--set {shlex.quote(str(override))}" for override in record.get("overrides") or []]
    flags += [
        f"--env-kwarg {shlex.quote(f'{key}={json.dumps(value)}')}"
        for key, value in (record.get("env_kwargs") or {}).items()
    ]
    if record.get("hyperparams"):
        flags.append(f"--hyperparams {record['hyperparams']}")
    return flags


def settings_label(record: Mapping[str, Any], current_settings: Mapping[str, Any] | None = None) -> str:
    """
    A run's settings as a table names them: ``defaults`` or its exact flags, and whether the hyperparameter
    file's entry has changed since the run started.

    :param record: the run's JSON record
    :param current_settings: the file's entry today, with the run's overrides applied (``None``: not compared)
    :return: e.g. ``defaults``, ``--set tau=0.1``, ``defaults (the yml entry has changed since)``
    """
    label = " ".join(settings_flags(record)) or DEFAULT_SETTINGS
    recorded = record.get("settings")
    if (
        current_settings is not None
        and recorded is not None
        and as_recorded_json(recorded) != as_recorded_json(current_settings)
    ):
        label += " (the yml entry has changed since)"
    return label


def as_recorded_json(value: Any) -> Any:
    """
    A value as its JSON record holds it (tuples become lists, other objects their strings), without the
    ``use_sde`` SB3 writes into the ``policy_kwargs`` it is given (records made before they were copied hold it).
    """

    def without_sb3_additions(item: Any) -> Any:
        if isinstance(item, dict):
            return {key: without_sb3_additions(inner) for key, inner in item.items() if key != "use_sde"}
        if isinstance(item, list):
            return [without_sb3_additions(inner) for inner in item]
        return item

    return without_sb3_additions(json.loads(json.dumps(value, default=str)))


def merged_command(commands: Mapping[int, str]) -> str:
    """
    One command for the seeds of a run: the seeds' commands differ only in ``--seeds``, so they are given once
    with every seed; commands that differ otherwise are listed apart.

    :param commands: ``{seed: command}``
    :return: e.g. ``python benchmarks/reproduce.py run --algo hits ... --seeds 0 1 2 ...``
    """
    by_pattern: dict[str, list[int]] = {}
    for seed, command in sorted(commands.items()):
        pattern = re.sub(r"--seeds \d+", "--seeds {seeds}", command, count=1)
        by_pattern.setdefault(pattern, []).append(seed)
    return "; ".join(
        pattern.replace("{seeds}", " ".join(str(seed) for seed in seeds)) for pattern, seeds in by_pattern.items()
    )
