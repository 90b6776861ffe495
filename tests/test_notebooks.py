"""The example notebooks run from top to bottom (the quick start's training shortened)."""

import pathlib

import pytest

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
