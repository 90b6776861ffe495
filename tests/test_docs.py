"""The documentation builds without a warning, and the README's commands are those CI runs."""

import pathlib
import subprocess
import sys

import pytest

# Tens of seconds each: with the whole suite, not the fast development run.
pytestmark = pytest.mark.slow

ROOT = pathlib.Path(__file__).resolve().parent.parent


def test_docs_build_without_warnings(tmp_path: pathlib.Path) -> None:
    for module in ("sphinx", "sphinx_rtd_theme", "myst_parser"):
        pytest.importorskip(module)
    command = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", "docs", str(tmp_path)]
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    assert (tmp_path / "index.html").is_file()
    # The API reference is generated from the docstrings.
    assert "HierarchicalReplayBuffer" in (tmp_path / "api" / "buffers.html").read_text()


def test_readme_test_command_is_the_ci_command() -> None:
    ci_command = (ROOT / ".ci" / "run").read_text().strip().splitlines()[-1]
    assert ci_command in (ROOT / "README.md").read_text().splitlines()
