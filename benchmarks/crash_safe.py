"""
Files that survive ``kill -9`` at any instant, for runs that live for days across many processes.

- :func:`write_atomic`: a file is replaced whole or not at all (written beside it, then ``os.replace``).
- :class:`Checkpoint` / :func:`read_pointer` / :func:`write_pointer`: a run's checkpoints are versioned folders;
  one small pointer file, replaced atomically, names the current one, so that everything a checkpoint holds
  switches at one instant.
- :func:`run_lock`: one writer per run; a second is refused with the holder's pid.
- :func:`end_with_parent`: a worker process ends when the process that started it dies.
- :func:`crash_point`: named points where a fault test makes the process die (:data:`CRASH_ENV`).
"""

from __future__ import annotations

import contextlib
import csv
import ctypes
import dataclasses
import json
import os
import pathlib
import secrets
import signal
import sys
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

# ``point:n[,point:n...]``: the process ends (``os._exit``) the n-th time it reaches a named point.
CRASH_ENV = "REPRODUCE_CRASH_AT"
# The exit code of such an end, told apart from errors.
CRASH_EXIT_CODE = 86
# The pointer file of a run's checkpoint folder.
POINTER = "CURRENT"
# Linux's prctl option that sends a signal to a process when its parent dies.
PR_SET_PDEATHSIG = 1
# How often a worker looks whether its parent is still alive (where prctl is missing).
PARENT_POLL_SECONDS = 1.0

_times_reached: dict[str, int] = {}


class RunLockedError(RuntimeError):
    """Another process is writing this run."""


def crash_point(name: str) -> None:
    """
    End the process here if :data:`CRASH_ENV` asks for it (fault tests), as a kill would: no cleanup, no flush.

    :param name: the point, e.g. ``checkpoint.pointer-written``
    """
    spec = os.environ.get(CRASH_ENV)
    if not spec:
        return
    _times_reached[name] = _times_reached.get(name, 0) + 1
    for item in spec.split(","):
        point, _, count = item.partition(":")
        if point == name and _times_reached[name] == int(count or 1):
            os._exit(CRASH_EXIT_CODE)


def fsync_path(path: pathlib.Path) -> None:
    """Flush a file's or folder's data to disk (a checkpoint then also survives a power cut)."""
    descriptor = os.open(path, os.O_RDONLY)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


def write_atomic(path: pathlib.Path, data: str | bytes) -> None:
    """
    Replace ``path`` by ``data`` whole: a kill at any instant leaves the old file or the new one.

    :param path: the file
    :param data: its new content
    """
    temporary = path.with_name(path.name + ".tmp")
    with temporary.open("wb") as handle:
        handle.write(data.encode() if isinstance(data, str) else data)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(temporary, path)
    fsync_path(path.parent)


def write_csv_atomic(path: pathlib.Path, fieldnames: Sequence[str], rows: Sequence[Mapping[str, Any]]) -> None:
    """
    Replace a CSV file by ``rows`` whole (:func:`write_atomic`, row by row into the file beside it).

    :param path: the CSV file
    :param fieldnames: its columns; a row's missing ones are left empty
    :param rows: the rows
    """
    temporary = path.with_name(path.name + ".tmp")
    with temporary.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fieldnames, restval="")
        writer.writeheader()
        for row in rows:
            writer.writerow(row)
            handle.flush()
            crash_point("results.row-rewritten")
        os.fsync(handle.fileno())
    os.replace(temporary, path)
    fsync_path(path.parent)


@dataclasses.dataclass(frozen=True)
class Checkpoint:
    """
    What a run's pointer file says: the current checkpoint and the results that belong to it.

    :param version: the checkpoint's folder name inside the run's checkpoint folder (also names its buffers file)
    :param steps: env steps trained at the checkpoint
    :param csv_rows: evaluation rows of the results CSV that belong to the checkpoint (later rows are dropped)
    :param wall_seconds: training wall-clock seconds up to the checkpoint
    """

    version: str
    steps: int
    csv_rows: int
    wall_seconds: float


def new_version(steps: int) -> str:
    """A fresh checkpoint folder name: the steps (so folders sort by them) and a random part (unique per save)."""
    return f"v{steps:012d}-{secrets.token_hex(4)}"


def read_pointer(folder: pathlib.Path) -> Checkpoint | None:
    """
    The current checkpoint of a run's checkpoint folder (``None`` without a pointer).

    :param folder: the run's checkpoint folder
    """
    path = folder / POINTER
    if not path.exists():
        return None
    try:
        return Checkpoint(**json.loads(path.read_text()))
    except (ValueError, TypeError) as error:  # written atomically: only a hand edit or a disk fault gets here
        raise ValueError(
            f"{path} is not a checkpoint pointer ({error}); restore it from git or delete the run."
        ) from error


def write_pointer(folder: pathlib.Path, checkpoint: Checkpoint) -> None:
    """Make ``checkpoint`` the run's current one, in one atomic replace."""
    crash_point("checkpoint.before-pointer")
    write_atomic(folder / POINTER, json.dumps(dataclasses.asdict(checkpoint)) + "\n")
    crash_point("checkpoint.pointer-written")


@contextlib.contextmanager
def run_lock(path: pathlib.Path, run: str) -> Iterator[None]:
    """
    Hold a run's lock for the block: a second process that asks for it is refused (:class:`RunLockedError`) with
    the pid of the one holding it. The lock ends with its holder, however it ends (``kill -9`` too).

    :param path: the lock file (on this machine's disk: not shared through git)
    :param run: the run's name, for the message
    """
    import fcntl

    path.parent.mkdir(parents=True, exist_ok=True)
    handle = path.open("a+")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.seek(0)
        holder = handle.read().strip() or "unknown"
        handle.close()
        raise RunLockedError(
            f"{run} is being written by process {holder} (lock {path}): two writers would mix their checkpoints "
            f"and rows. Wait for it to end, or stop it (kill {holder}) and start this command again."
        ) from None
    try:
        handle.seek(0)
        handle.truncate()
        handle.write(f"{os.getpid()}\n")
        handle.flush()
        yield
    finally:
        handle.close()  # the file stays: deleting it would let a process that opened it lock a removed file


def end_with_parent(parent_pid: int) -> None:
    """
    Make this process end when ``parent_pid`` (its parent) dies, e.g. as a ``multiprocessing.Pool`` initializer:
    a worker left running would go on writing rows and checkpoints beside a resume.

    On Linux the kernel sends SIGKILL at the parent's death (``prctl(PR_SET_PDEATHSIG)``); everywhere a
    watchdog thread also polls the parent's pid.

    :param parent_pid: ``os.getpid()`` of the parent
    """
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent_pid:  # the parent died before the signal was asked for
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent_pid,), name="parent-watchdog", daemon=True).start()


def _watch_parent(parent_pid: int) -> None:
    """End the process (as a kill would) once it has another parent than ``parent_pid``."""
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_SECONDS)
    os._exit(1)
