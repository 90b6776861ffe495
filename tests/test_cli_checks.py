"""``sb3-hits check-env`` and ``sb3-hits diagnose``."""

from __future__ import annotations

import pathlib

import pytest

from sb3_hits import HAC, HiTS
from sb3_hits.cli import main


def test_check_env_prints_the_report(capsys: pytest.CaptureFixture) -> None:
    assert main(["check-env", "--env", "MomentumGate-v1", "--n-steps", "300"]) == 0
    assert capsys.readouterr().out.startswith("MomentumGate-v1: 0 error(s), 0 warning(s)\n- nothing to fix")
    assert main(["check-env", "--env", "MomentumGate-v1", "--n-steps", "300", "--delta-t-max", "0.5"]) == 2
    assert "Δt_max = 0.5 env steps is below 1" in capsys.readouterr().err


def test_diagnose_a_saved_model(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture) -> None:
    model = HiTS("MultiInputPolicy", "MomentumGate-v1", subgoal_budget=3, seed=0)
    model.learn(100)
    model.save(tmp_path / "hits.zip")
    assert main(["diagnose", "--env", "MomentumGate-v1", "--model", str(tmp_path / "hits.zip"), "-n", "2"]) == 0
    out = capsys.readouterr().out
    assert "2 episodes of the deterministic policy" in out
    assert "subgoal_budget            3" in out and "- " in out


def test_diagnose_refuses_a_hac_model_and_names_the_command_that_runs_it(
    tmp_path: pathlib.Path, capsys: pytest.CaptureFixture
) -> None:
    HAC("MultiInputPolicy", "MomentumGate-v1", seed=0).save(tmp_path / "hac.zip")
    assert main(["diagnose", "--env", "MomentumGate-v1", "--model", str(tmp_path / "hac.zip")]) == 2
    error = capsys.readouterr().err
    assert "holds a hac model: diagnose measures HiTS models" in error
    assert f"sb3-hits enjoy --algo hac --env MomentumGate-v1 --model {tmp_path / 'hac.zip'}" in error
