"""A reproduction run killed at many instants resumes each time and ends as a run that was never killed."""

from __future__ import annotations

import collections
import json
import os
import pathlib
import random
import signal
import subprocess
import sys
import textwrap
import time
from typing import Any

import pytest

BENCHMARKS = pathlib.Path(__file__).resolve().parent.parent / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))

import crash_safe  # noqa: E402
import reproduce  # noqa: E402
from run_compare import assert_same_buffers, assert_same_parameters  # noqa: E402

STEPS, EVAL_EVERY = 3500, 100
JOB = {
    "algo": "hits", "env": "MomentumGate-v1", "seed": 0, "steps": STEPS, "eval_every": EVAL_EVERY,
    "eval_episodes": 1, "tag": "", "hyperparams": None, "learner": "FastSAC",
    "overrides": ["learner_kwargs.buffer_size=5000", "learner_kwargs.batch_size=32"],
}  # fmt: skip
# Kills at named points (crash_safe.CRASH_ENV, "point:n": the n-th time the process gets there). A second
# occurrence lets the process save one checkpoint first, so that the run moves on between kills.
NAMED_KILLS = [
    "evaluation.row-written:2",  # the row is in the CSV, its checkpoint is not written
    "checkpoint.model-written:2",
    "checkpoint.rng-written:2",
    "checkpoint.buffers-partial:2",  # the buffers written beside their final name
    "checkpoint.buffers-written:2",
    "checkpoint.version-renamed:2",  # the whole version in place, the pointer not moved
    "checkpoint.before-pointer:2",
    "checkpoint.pointer-written:2",  # the pointer moved, the previous version not yet removed
    "checkpoint.stale-removed:1",  # in the recovery of that previous version
    "checkpoint.stale-removed:3",  # half-way through removing the previous version after a save
    "results.row-rewritten:2",  # in the CSV rewrite at a resume
    "checkpoint.model-written:1",  # in a process's first save: no progress
]
# kill -9 at random times: half of them this many seconds after the start (a process takes 2-4 s to import, load
# and recover), half within this many seconds after the process's first checkpoint (inside training, evaluation
# or a checkpoint write), so that the run cannot finish before the kills end, however fast the machine.
RANDOM_KILLS = 6
SECONDS_AFTER_START = (0.5, 4.0)
SECONDS_AFTER_CHECKPOINT = (0.0, 1.5)
DRIVER = """
    import json, pathlib, sys
    sys.path.insert(0, {benchmarks!r})
    import reproduce

    root = pathlib.Path(sys.argv[1])
    reproduce.RESULTS, reproduce.CHECKPOINTS = root / "results", root / "checkpoints"
    print(reproduce.run_seed(json.loads(sys.argv[2])), flush=True)
"""


def launch(driver: pathlib.Path, root: pathlib.Path, named_kill: str | None) -> subprocess.Popen[bytes]:
    """Start the run (or its resume) in a process of its own, to die at ``named_kill`` if given."""
    environment = {key: value for key, value in os.environ.items() if key != crash_safe.CRASH_ENV}
    if named_kill:
        environment[crash_safe.CRASH_ENV] = named_kill
    command = [sys.executable, str(driver), str(root), json.dumps(JOB)]
    return subprocess.Popen(command, env=environment, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def kill_plan(seed: int) -> list[tuple[str, Any]]:
    """The named kills with the random ``kill -9`` times (``("start" | "checkpoint", seconds)``) among them."""
    generator = random.Random(seed)
    plan: list[tuple[str, Any]] = [("named", point) for point in NAMED_KILLS]
    for index in range(RANDOM_KILLS):
        after, window = ("start", SECONDS_AFTER_START) if index % 2 else ("checkpoint", SECONDS_AFTER_CHECKPOINT)
        plan.insert(generator.randrange(len(plan) + 1), ("kill -9", (after, generator.uniform(*window))))
    return plan


def kill_at_random(process: subprocess.Popen[bytes], folder: pathlib.Path, after: str, seconds: float) -> None:
    """``kill -9`` the process ``seconds`` after its start or after its first checkpoint (if it still runs)."""
    if after == "checkpoint":
        start = crash_safe.read_pointer(folder) if folder.exists() else None
        while process.poll() is None and (crash_safe.read_pointer(folder) if folder.exists() else None) == start:
            time.sleep(0.02)
    try:
        process.wait(timeout=seconds)
    except subprocess.TimeoutExpired:
        os.kill(process.pid, signal.SIGKILL)


def csv_rows(path: pathlib.Path) -> list[list[str]]:
    return [line.split(",") for line in path.read_text().splitlines()[1:]]


@pytest.mark.slow
def test_a_run_killed_at_many_instants_ends_as_a_clean_run_resumed_at_the_same_checkpoints(
    tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """
    The run is killed 18 times (12 named points: inside the checkpoint write, its cleanup, the recovery and the
    CSV rewrite; 6 ``kill -9`` at random times, at the start or inside training, evaluation and checkpoint
    writes) and resumed after each kill. Then:

    - the CSV has every evaluation (every ``EVAL_EVERY`` steps) once: no row lost, none doubled;
    - the replay buffers hold exactly the transitions of a clean run, and the parameters are bit-identical, where
      the RNG states allow: the checkpoints restore NumPy's, torch's, Python's and the hierarchy's generators,
      but not the env's state nor the episode under way, which a resume loses (the env restarts from the run's
      seed). So a resumed run is compared with a clean run stopped and resumed at the same checkpoints (those
      the kills sent the run back to), not with one uninterrupted process: that one goes on with its episode.
    """
    root = tmp_path / "faulty"
    driver = tmp_path / "driver.py"
    driver.write_text(textwrap.dedent(DRIVER.format(benchmarks=str(BENCHMARKS))))
    monkeypatch.setattr(reproduce, "RESULTS", root / "results")
    monkeypatch.setattr(reproduce, "CHECKPOINTS", root / "checkpoints")
    folder, csv_path = reproduce.run_paths("hits", "MomentumGate-v1", 0)
    resumed_from: list[int] = []
    endings: collections.Counter[str] = collections.Counter()
    history: list[tuple[str, Any, int, int]] = []
    for kind, how in [*kill_plan(seed=0), ("none", None)]:
        checkpoint = crash_safe.read_pointer(folder) if folder.exists() else None
        if checkpoint is not None:
            resumed_from.append(checkpoint.steps)
        process = launch(driver, root, how if kind == "named" else None)
        if kind == "kill -9":
            kill_at_random(process, folder, *how)
        _, errors = process.communicate(timeout=600)
        code = process.returncode
        endings[{crash_safe.CRASH_EXIT_CODE: "named kill", -signal.SIGKILL: "kill -9", 0: "finished"}[code]] += 1
        assert code in (0, crash_safe.CRASH_EXIT_CODE, -signal.SIGKILL), errors.decode()
        after = crash_safe.read_pointer(folder) if folder.exists() else None
        history.append((kind, how, code, after.steps if after else 0))
        if kind != "none":
            assert code != 0, f"the run finished before the kill {how}: give it more steps ({history})"
    faulty_rows = csv_rows(csv_path)
    faulty_buffers = reproduce.buffer_path(folder)
    faulty = reproduce.load_checkpoint("hits", "MomentumGate-v1", folder, "FastSAC")

    # The clean run: stopped and resumed (in this process) at each checkpoint the kills sent the run back to.
    monkeypatch.setattr(reproduce, "RESULTS", tmp_path / "clean" / "results")
    monkeypatch.setattr(reproduce, "CHECKPOINTS", tmp_path / "clean" / "checkpoints")
    for target in [*sorted(set(resumed_from)), STEPS]:
        reproduce.run_seed({**JOB, "steps": target})
    clean_folder, clean_csv = reproduce.run_paths("hits", "MomentumGate-v1", 0)
    clean_rows = csv_rows(clean_csv)
    clean = reproduce.load_checkpoint("hits", "MomentumGate-v1", clean_folder, "FastSAC")

    expected_steps = [str(steps) for steps in range(EVAL_EVERY, STEPS + 1, EVAL_EVERY)]
    counts = collections.Counter(row[0] for row in faulty_rows)
    lost = sum(1 for steps in expected_steps if counts[steps] == 0)
    doubled = sum(count - 1 for count in counts.values() if count > 1)
    print(
        f"\nkill instants tried: {len(NAMED_KILLS) + RANDOM_KILLS} ({len(NAMED_KILLS)} named, {RANDOM_KILLS} "
        f"kill -9 at random times); process endings: {dict(endings)}; resumes: {len(resumed_from)} (from steps "
        f"{resumed_from}); rows lost: {lost}; rows doubled: {doubled}"
    )
    assert [row[0] for row in faulty_rows] == expected_steps and (lost, doubled) == (0, 0)
    assert endings["named kill"] == len(NAMED_KILLS) and endings["finished"] == 1
    # Every column but the wall-clock time is the clean run's.
    assert [row[:3] + row[4:] for row in faulty_rows] == [row[:3] + row[4:] for row in clean_rows]
    assert faulty.num_timesteps == clean.num_timesteps == STEPS
    assert_same_buffers(faulty_buffers, reproduce.buffer_path(clean_folder))
    assert_same_parameters(faulty, clean)
    # Nothing is left over from the killed saves.
    assert sorted(path.name for path in folder.iterdir()) == sorted([crash_safe.POINTER, faulty_buffers.stem])
    assert [path.name for path in faulty_buffers.parent.iterdir()] == [faulty_buffers.name]
