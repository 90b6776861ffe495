"""
Optuna storages for studies that several processes or machines share.

* a file ending in ``.db``, ``.sqlite`` or ``.sqlite3``: SQLite (one machine, a few workers);
* a file ending in ``.log`` or ``.journal``: Optuna's journal file, safe for many processes, also on a shared
  file system (rl-zoo uses the ``.log`` convention too);
* a URL (``sqlite:///study.db``, ``postgresql://user:password@host/db``, ``mysql://...``): any RDB storage.

RDB storages (SQLite included) record a heartbeat of every running trial. A trial whose worker stopped without
finishing it (a killed process, a machine that went away) is marked failed once its heartbeat is older than
:data:`STALE_TRIAL_SECONDS`, when a worker next starts a trial of the study, and its parameters are queued again
(at most :data:`STALE_TRIAL_RETRIES` times). A study can so be resumed by running the same ``sb3-hits tune``
command again, without a dead trial holding one of ``--max-total-trials``. Journal files have no heartbeat.
"""

from __future__ import annotations

import pathlib
import warnings

import optuna
from optuna.storages import BaseStorage, JournalStorage, RDBStorage, RetryHeartbeatStaleTrialCallback
from optuna.storages.journal import JournalFileBackend

from sb3_hits.zoo.hyperparams import ZooError

SQLITE_SUFFIXES = (".db", ".sqlite", ".sqlite3")
JOURNAL_SUFFIXES = (".log", ".journal")
# Workers on one SQLite file wait for each other's writes instead of failing with "database is locked".
SQLITE_TIMEOUT_SECONDS = 60
# Running trials write a heartbeat this often; one silent for STALE_TRIAL_SECONDS is taken as dead.
HEARTBEAT_SECONDS = 60
STALE_TRIAL_SECONDS = 300
STALE_TRIAL_RETRIES = 3


def storage_file(storage: str) -> pathlib.Path | None:
    """The file behind a SQLite or journal storage, ``None`` for a database server."""
    if storage.startswith("sqlite:///"):
        return pathlib.Path(storage.removeprefix("sqlite:///"))
    if "://" in storage:
        return None
    return pathlib.Path(storage)


def open_storage(storage: str, must_exist: bool = False, stale_trial_seconds: int = STALE_TRIAL_SECONDS) -> BaseStorage:
    """
    Open (or create) an Optuna storage.

    :param storage: a SQLite or journal file, or a storage URL (see the module docstring)
    :param must_exist: the storage must already hold studies (reading results, not starting a study)
    :param stale_trial_seconds: RDB storages: seconds without a heartbeat after which a running trial is failed
        and its parameters queued again
    :return: the storage
    """
    path = storage_file(storage)
    if path is not None:
        if not path.parent.is_dir():
            raise ZooError(f"The folder {path.parent} of the Optuna storage {storage} does not exist.")
        if must_exist and not path.is_file():
            raise ZooError(f"No Optuna storage at {path}: run `sb3-hits tune` with --storage {storage} first.")
    try:
        if path is not None and "://" not in storage:
            if path.suffix in JOURNAL_SUFFIXES:
                return JournalStorage(JournalFileBackend(str(path)))
            if path.suffix not in SQLITE_SUFFIXES:
                raise ZooError(
                    f"Cannot tell the kind of storage {storage!r}: use a SQLite file ({', '.join(SQLITE_SUFFIXES)}), "
                    f"a journal file ({', '.join(JOURNAL_SUFFIXES)}) or a storage URL such as "
                    "postgresql://user:password@host/database."
                )
            storage = f"sqlite:///{path}"
        engine_kwargs = {"connect_args": {"timeout": SQLITE_TIMEOUT_SECONDS}} if storage.startswith("sqlite") else {}
        with warnings.catch_warnings():
            # Optuna marks heartbeats experimental since 2.8; they are what makes a study resumable.
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            return RDBStorage(
                storage,
                engine_kwargs=engine_kwargs,
                heartbeat_interval=min(HEARTBEAT_SECONDS, stale_trial_seconds),
                grace_period=stale_trial_seconds,
                heartbeat_stale_trial_callback=RetryHeartbeatStaleTrialCallback(max_retry=STALE_TRIAL_RETRIES),
            )
    except ZooError:
        raise
    except Exception as error:  # SQLAlchemy's errors (missing driver, unreachable server) are not one class
        raise ZooError(f"Cannot open the Optuna storage {storage!r}: {type(error).__name__}: {error}") from error


def load_existing_study(storage: BaseStorage, study_name: str, storage_name: str) -> optuna.Study:
    """
    A study that must exist, with the names of the storage's studies if it does not.

    :param storage: the opened storage
    :param study_name: the study
    :param storage_name: how the user named the storage, for the error message
    :return: the study
    """
    names = optuna.get_all_study_names(storage)
    if study_name not in names:
        known = ", ".join(names) if names else "none"
        raise ZooError(f"No study {study_name!r} in {storage_name} (its studies: {known}).")
    return optuna.load_study(study_name=study_name, storage=storage)
