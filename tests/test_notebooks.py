"""The example notebooks run from top to bottom, those that train at a reduced budget."""

import pathlib

import pytest

# Tens of seconds each: with the whole suite, not the fast development run.
pytestmark = pytest.mark.slow

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

EXAMPLES = pathlib.Path(__file__).resolve().parent.parent / "examples"


def run_notebook(name: str, workdir: pathlib.Path) -> list:
    notebook = nbformat.read(EXAMPLES / name, as_version=4)
    client = nbclient.NotebookClient(
        notebook, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(workdir)}}
    )
    client.execute()
    return [output for cell in notebook.cells if cell.cell_type == "code" for output in cell.outputs]


@pytest.mark.slow
def test_quickstart_notebook_runs(tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SB3_HITS_NOTEBOOK_STEPS", "4000")
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    outputs = run_notebook("quickstart.ipynb", tmp_path)
    text = "".join(output.get("text", "") for output in outputs if output.output_type == "stream")
    assert "timed subgoals; episode ended at step" in text
    assert (tmp_path / "notebook_logs" / "hits_momentum_gate.zip").is_file()
    assert sum("image/png" in output.get("data", {}) for output in outputs) == 2


def test_reproduction_results_notebook_runs() -> None:
    outputs = run_notebook("reproduction_results.ipynb", EXAMPLES)
    text = "".join(output.get("text", "") for output in outputs if output.output_type == "stream")
    assert "python benchmarks/reproduce.py run --algo hits --env Drawbridge-v1" in text
    assert "hits-released_seed0" in text
    assert sum("image/png" in output.get("data", {}) for output in outputs) == 2


def test_custom_env_notebook_runs(tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SB3_HITS_NOTEBOOK_STEPS", "400")
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    outputs = run_notebook("custom_env.ipynb", tmp_path)
    text = "".join(output.get("text", "") for output in outputs if output.output_type == "stream")
    # The hand-written policies: going at once always hits the lowered barrier, waiting always succeeds.
    assert "go at once    : success rate 0.00 over 20 episodes" in text
    assert "wait, then go : success rate 1.00 over 20 episodes" in text
    assert "HiTS     success per evaluation:" in text and "SAC+HER  success per evaluation:" in text
    assert (tmp_path / "logs_hits" / "evaluations.npz").is_file()
    assert sum("image/png" in output.get("data", {}) for output in outputs) == 2


def test_platforms_subgoals_notebook_runs() -> None:
    outputs = run_notebook("platforms_subgoals.ipynb", EXAMPLES)
    text = "".join(output.get("text", "") for output in outputs if output.output_type == "stream")
    # The committed models' deterministic episode of seed 0 (benchmarks/results/Platforms-v1/checkpoints/).
    assert "HiTS: 318 steps, success True, 7 subgoals" in text
    assert "HAC: 32 steps, success False, 10 subgoals" in text
    assert sum("image/png" in output.get("data", {}) for output in outputs) == 1


def test_tuning_notebook_runs(tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SB3_HITS_NOTEBOOK_STEPS", "400")
    monkeypatch.setenv("SB3_HITS_NOTEBOOK_TRIALS", "2")
    monkeypatch.setenv("SB3_HITS_NOTEBOOK_EVAL_EPISODES", "3")
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    outputs = run_notebook("tuning.ipynb", tmp_path)
    text = "".join(output.get("text", "") for output in outputs if output.output_type == "stream")
    assert "Study 'hits-MomentumGate-v1' (study.log): 2 trials" in text
    assert "2 trials, best #" in text
    assert (tmp_path / "logs" / "hits" / "best_hits-MomentumGate-v1.yml").is_file()
    # The optimization history and the slice plot, and the importances when the two trials' values differ.
    assert sum("image/png" in output.get("data", {}) for output in outputs) >= 2
