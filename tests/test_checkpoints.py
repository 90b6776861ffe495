"""Crash-safe checkpoints of benchmarks/reproduce.py: recovery from every leftover state, the run lock, the CSV
rewrite, workers that end with their parent."""

from __future__ import annotations

import json
import os
import pathlib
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
from run_compare import assert_same_buffers  # noqa: E402


def gate_job(steps: int, eval_every: int) -> dict[str, Any]:
    """A short HiTS run on MomentumGate-v1 with small buffers (fast checkpoints)."""
    return {
        "algo": "hits", "env": "MomentumGate-v1", "seed": 0, "steps": steps, "eval_every": eval_every,
        "eval_episodes": 1, "tag": "", "hyperparams": None, "learner": "FastSAC",
        "overrides": ["learner_kwargs.buffer_size=2000", "learner_kwargs.batch_size=32"],
    }  # fmt: skip


@pytest.fixture(scope="module")
def two_checkpoints(tmp_path_factory: pytest.TempPathFactory) -> dict[int, dict[str, bytes]]:
    """The files of one run's checkpoints at 100 and 200 steps: ``{steps: {"model.zip"|"rng.pkl"|"buffers": ...}}``."""
    root = tmp_path_factory.mktemp("run")
    saved: dict[int, dict[str, bytes]] = {}
    with pytest.MonkeyPatch.context() as monkeypatch:
        monkeypatch.setattr(reproduce, "RESULTS", root / "results")
        monkeypatch.setattr(reproduce, "CHECKPOINTS", root / "checkpoints")
        folder, csv_path = reproduce.run_paths("hits", "MomentumGate-v1", 0)
        for steps in (100, 200):
            reproduce.run_seed(gate_job(steps, 100))
            files = reproduce.checkpoint_files(folder)
            saved[steps] = {name: (files / name).read_bytes() for name in ("model.zip", "rng.pkl")}
            saved[steps]["buffers"] = reproduce.buffer_path(folder).read_bytes()
        saved[0] = {"csv": csv_path.read_bytes(), "json": csv_path.with_suffix(".json").read_bytes()}
    return saved


@pytest.fixture
def run_folder(tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch) -> pathlib.Path:
    """An empty run (its CSV and record in place) whose results and buffers go under ``tmp_path``."""
    monkeypatch.setattr(reproduce, "RESULTS", tmp_path / "results")
    monkeypatch.setattr(reproduce, "CHECKPOINTS", tmp_path / "checkpoints")
    folder, _ = reproduce.run_paths("hits", "MomentumGate-v1", 0)
    folder.parent.mkdir(parents=True)
    return folder


def write_legacy(
    target: pathlib.Path, files: dict[str, bytes], names: tuple[str, ...] = ("model.zip", "rng.pkl"), at: int = 0
) -> None:
    """Write a checkpoint folder of the layout from before versioned checkpoints, its files stamped at ``at`` s."""
    target.mkdir(parents=True, exist_ok=True)
    for name in names:
        (target / name).write_bytes(files[name])
        os.utime(target / name, ns=(at * 10**9, at * 10**9))


def write_legacy_buffers(folder: pathlib.Path, files: dict[str, bytes], at: int) -> None:
    path = reproduce.legacy_buffer_path(folder)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(files["buffers"])
    os.utime(path, ns=(at * 10**9, at * 10**9))


def write_results(folder: pathlib.Path, saved: dict[int, dict[str, bytes]], extra: str = "") -> pathlib.Path:
    """The run's CSV (rows at 100 and 200 steps, then ``extra``) and record."""
    csv_path = folder.parent.parent / f"{folder.name}.csv"
    csv_path.write_bytes(saved[0]["csv"] + extra.encode())
    csv_path.with_suffix(".json").write_bytes(saved[0]["json"])
    return csv_path


# Legacy saves wrote `<run>.saving/model.zip` (stamped 10 s here), replaced the buffers, wrote its rng.pkl, renamed
# `<run>` to `<run>.old` and `<run>.saving` to `<run>`, then deleted `<run>.old`. Per state: the steps of the
# checkpoint in each folder (and the files there), the buffers' steps and time, and the checkpoint expected.
LEGACY_STATES: dict[str, dict[str, Any]] = {
    # A kill while `<run>.old` was being deleted (resumes then failed at the rename, the buffers growing each time).
    "killed deleting <run>.old": dict(run=200, old=(100, ("model.zip",)), buffers=(200, 20), expect=(200, True)),
    # A kill between the two renames: `<run>.saving` is whole, with the buffers that match it.
    "killed between the renames": dict(old=(100, None), saving=(200, None), rng_at=30, buffers=(200, 20),
                                       expect=(200, True)),
    # A kill after the buffers were replaced, before the RNG states: the buffers match no whole checkpoint.
    "killed before the rng states": dict(run=100, saving=(200, ("model.zip",)), buffers=(200, 20),
                                         expect=(100, False)),
    # A kill before the buffers were replaced: `<run>` and the buffers still match.
    "killed before the buffers": dict(run=100, saving=(200, ("model.zip",)), buffers=(100, 5), expect=(100, True)),
    "a whole checkpoint": dict(run=200, buffers=(200, 20), expect=(200, True)),
    "a fresh clone (no buffers)": dict(run=200, expect=(200, False)),
}  # fmt: skip


@pytest.mark.parametrize("state", list(LEGACY_STATES))
def test_every_leftover_state_of_the_legacy_layout_resumes_from_its_latest_whole_checkpoint(
    state: str, two_checkpoints: dict[int, dict[str, bytes]], run_folder: pathlib.Path
) -> None:
    case = LEGACY_STATES[state]
    folder = run_folder
    whole = ("model.zip", "rng.pkl")
    if "run" in case:
        write_legacy(folder, two_checkpoints[case["run"]], at=1)
    if "old" in case:
        steps, names = case["old"]
        write_legacy(folder.with_name(folder.name + ".old"), two_checkpoints[steps], names or whole, at=1)
    if "saving" in case:
        steps, names = case["saving"]
        staging = folder.with_name(folder.name + ".saving")
        write_legacy(staging, two_checkpoints[steps], names or whole, at=10)
        if "rng_at" in case:
            os.utime(staging / "rng.pkl", ns=(case["rng_at"] * 10**9,) * 2)
    if "buffers" in case:
        steps, at = case["buffers"]
        write_legacy_buffers(folder, two_checkpoints[steps], at)
    csv_path = write_results(folder, two_checkpoints, extra="300,0.0,-10")  # a half-written row
    checkpoint = reproduce.recover_checkpoint(folder)
    steps, with_buffers = case["expect"]
    assert checkpoint is not None and checkpoint.steps == steps
    assert checkpoint.csv_rows == steps // 100 and checkpoint.wall_seconds > 0
    files = reproduce.checkpoint_files(folder)
    assert (files / "model.zip").read_bytes() == two_checkpoints[steps]["model.zip"]
    assert reproduce.buffer_path(folder).exists() == with_buffers
    if with_buffers:
        assert reproduce.buffer_path(folder).read_bytes() == two_checkpoints[steps]["buffers"]
    # Only the versioned checkpoint is left, beside the run's results.
    assert sorted(path.name for path in folder.iterdir()) == sorted([crash_safe.POINTER, checkpoint.version])
    assert sorted(path.name for path in folder.parent.iterdir()) == [folder.name]
    left = sorted(path.name for path in reproduce.CHECKPOINTS.rglob("*") if path.is_file())
    assert left == ([f"{checkpoint.version}.pkl"] if with_buffers else [])
    reproduce.keep_checkpoint_rows(csv_path, checkpoint)
    assert [line.split(",")[0] for line in csv_path.read_text().splitlines()[1:]] == ["100", "200"][: steps // 100]


def test_a_legacy_migration_killed_before_its_pointer_leaves_the_legacy_layout_whole(
    two_checkpoints: dict[int, dict[str, bytes]], run_folder: pathlib.Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    write_legacy(run_folder, two_checkpoints[200], at=1)
    write_legacy_buffers(run_folder, two_checkpoints[200], at=20)
    write_results(run_folder, two_checkpoints)

    def killed(point: str) -> None:
        if point == "migrate.version-renamed":
            raise SystemExit("killed")

    monkeypatch.setattr(reproduce, "crash_point", killed)
    with pytest.raises(SystemExit):
        reproduce.recover_checkpoint(run_folder)
    assert (run_folder / "model.zip").exists() and reproduce.legacy_buffer_path(run_folder).exists()
    monkeypatch.undo()
    monkeypatch.setattr(reproduce, "RESULTS", run_folder.parent.parent.parent)
    monkeypatch.setattr(reproduce, "CHECKPOINTS", run_folder.parent.parent.parent.parent / "checkpoints")
    checkpoint = reproduce.recover_checkpoint(run_folder)
    assert checkpoint is not None and checkpoint.steps == 200
    assert reproduce.buffer_path(run_folder).read_bytes() == two_checkpoints[200]["buffers"]
    assert len([path for path in run_folder.iterdir() if path.is_dir()]) == 1


def test_unfinished_versioned_saves_are_removed_and_the_pointer_wins(
    two_checkpoints: dict[int, dict[str, bytes]], run_folder: pathlib.Path
) -> None:
    current, unfinished = crash_safe.new_version(100), crash_safe.new_version(200)
    for version, steps in ((current, 100), (unfinished, 200), (f"{crash_safe.new_version(200)}.partial", 200)):
        write_legacy(run_folder / version, two_checkpoints[steps])
        buffers = reproduce.buffers_folder(run_folder) / f"{version.removesuffix('.partial')}.pkl"
        buffers.parent.mkdir(parents=True, exist_ok=True)
        buffers.write_bytes(two_checkpoints[steps]["buffers"])
    crash_safe.write_pointer(run_folder, crash_safe.Checkpoint(current, 100, 1, 1.5))
    (run_folder / f"{crash_safe.POINTER}.tmp").write_text("{")  # a pointer write killed half-way
    checkpoint = reproduce.recover_checkpoint(run_folder)
    assert checkpoint == crash_safe.Checkpoint(current, 100, 1, 1.5)
    assert sorted(path.name for path in run_folder.iterdir()) == sorted([crash_safe.POINTER, current])
    assert [path.name for path in reproduce.buffers_folder(run_folder).iterdir()] == [f"{current}.pkl"]
    assert reproduce.buffer_path(run_folder).read_bytes() == two_checkpoints[100]["buffers"]


def test_a_pointer_to_a_missing_version_says_how_to_recover(run_folder: pathlib.Path) -> None:
    run_folder.mkdir()
    crash_safe.write_pointer(run_folder, crash_safe.Checkpoint("v000000000100-00000000", 100, 1, 1.0))
    with pytest.raises(FileNotFoundError, match="names checkpoint v000000000100-00000000, which is missing"):
        reproduce.recover_checkpoint(run_folder)
    (run_folder / crash_safe.POINTER).write_text("not json")
    with pytest.raises(ValueError, match="is not a checkpoint pointer"):
        reproduce.recover_checkpoint(run_folder)


def test_the_csv_rewrite_keeps_the_checkpoint_rows_and_refuses_a_shortened_file(
    two_checkpoints: dict[int, dict[str, bytes]], run_folder: pathlib.Path
) -> None:
    csv_path = write_results(run_folder, two_checkpoints, extra="300,0.0,-10.0,5.0,,,\n40")
    reproduce.keep_checkpoint_rows(csv_path, crash_safe.Checkpoint("v", 200, 2, 1.0))
    assert csv_path.read_text().splitlines()[1:] == two_checkpoints[0]["csv"].decode().splitlines()[1:]
    assert not csv_path.with_name(csv_path.name + ".tmp").exists()
    with pytest.raises(ValueError, match="has 2 evaluation rows, its checkpoint at 300 steps counts 3"):
        reproduce.keep_checkpoint_rows(csv_path, crash_safe.Checkpoint("v", 300, 3, 1.0))


def test_a_csv_rewrite_killed_half_way_leaves_the_old_file(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "run.csv"
    path.write_text("steps\n1\n2\n3\n")
    script = f"""
        import os, sys
        sys.path.insert(0, {str(BENCHMARKS)!r})
        import crash_safe
        crash_safe.write_csv_atomic(__import__("pathlib").Path({str(path)!r}), ["steps"], [{{"steps": 1}}] * 3)
    """
    environment = {**os.environ, crash_safe.CRASH_ENV: "results.row-rewritten:2"}
    result = subprocess.run([sys.executable, "-c", textwrap.dedent(script)], env=environment, check=False)
    assert result.returncode == crash_safe.CRASH_EXIT_CODE
    assert path.read_text() == "steps\n1\n2\n3\n"


def test_a_second_writer_of_a_run_is_refused_with_the_pid_of_the_first(
    run_folder: pathlib.Path, capsys: pytest.CaptureFixture[str]
) -> None:
    lock = reproduce.lock_path(run_folder)
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            f"import sys; sys.path.insert(0, {str(BENCHMARKS)!r}); import crash_safe, pathlib, time\n"
            f"with crash_safe.run_lock(pathlib.Path({str(lock)!r}), 'run'):\n    print('locked', flush=True); "
            "time.sleep(60)",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        message = reproduce.run_seed(gate_job(100, 100))
        expected = f"hits_seed0 is being written by process {holder.pid} (lock {lock})"
        assert message.startswith(f"hits seed 0 not started: {expected}")
        assert expected in capsys.readouterr().out
        assert not run_folder.exists()  # nothing was touched
    finally:
        holder.kill()
        holder.wait()
    # The lock ends with its holder, even killed.
    with crash_safe.run_lock(lock, "run"):
        assert lock.read_text() == f"{os.getpid()}\n"


def test_pool_workers_end_when_their_parent_is_killed(tmp_path: pathlib.Path) -> None:
    pid_file = tmp_path / "worker.pid"
    script = f"""
        import multiprocessing, os, pathlib, sys, time
        sys.path.insert(0, {str(BENCHMARKS)!r})
        import crash_safe

        def work(path):
            pathlib.Path(path).write_text(str(os.getpid()))
            time.sleep(120)

        if __name__ == "__main__":
            context = multiprocessing.get_context("spawn")
            with context.Pool(1, crash_safe.end_with_parent, (os.getpid(),)) as pool:
                pool.apply({{"work": work}}["work"], ({str(pid_file)!r},))
    """
    (tmp_path / "parent.py").write_text(textwrap.dedent(script))
    parent = subprocess.Popen([sys.executable, str(tmp_path / "parent.py")])
    try:
        deadline = time.time() + 60
        while not pid_file.exists() or not pid_file.read_text():
            assert time.time() < deadline and parent.poll() is None, "the worker did not start"
            time.sleep(0.2)
        worker = int(pid_file.read_text())
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait()
        deadline = time.time() + 5
        while pid_alive(worker):
            assert time.time() < deadline, "the worker outlived its parent by 5 s"
            time.sleep(0.1)
    finally:
        parent.kill()


def pid_alive(pid: int) -> bool:
    """Whether a process runs under ``pid`` (a zombie, dead but not yet reaped by init, counts as ended)."""
    try:
        state = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state != "Z"


def test_a_resumed_run_keeps_its_results_and_versions_when_nothing_went_wrong(
    two_checkpoints: dict[int, dict[str, bytes]], tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(reproduce, "RESULTS", tmp_path / "results")
    monkeypatch.setattr(reproduce, "CHECKPOINTS", tmp_path / "checkpoints")
    folder, csv_path = reproduce.run_paths("hits", "MomentumGate-v1", 0)
    reproduce.run_seed(gate_job(100, 100))
    first = crash_safe.read_pointer(folder)
    reproduce.run_seed(gate_job(200, 100))
    second = crash_safe.read_pointer(folder)
    assert first is not None and second is not None
    assert (first.steps, first.csv_rows, second.steps, second.csv_rows) == (100, 1, 200, 2)
    assert second.version.startswith("v000000000200-") and not (folder / first.version).exists()
    # The same seed and schedule give the same run as the fixture's: the same transitions.
    fixture_buffers = tmp_path / "fixture_buffers.pkl"
    fixture_buffers.write_bytes(two_checkpoints[200]["buffers"])
    assert_same_buffers(reproduce.buffer_path(folder), fixture_buffers)
    assert json.loads(csv_path.with_suffix(".json").read_text())["steps"] == 200
