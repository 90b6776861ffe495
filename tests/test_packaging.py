"""The installed project: the wheel's files, the ``gymnasium.envs`` entry point and the plugins of other packages."""

from __future__ import annotations

import os
import pathlib
import shutil
import subprocess
import sys
import zipfile
from importlib.metadata import entry_points

import gymnasium as gym
import pytest

import sb3_hits_envs
from sb3_hits.registration import ENV_PLUGIN_GROUP

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    tomllib = pytest.importorskip("tomli")

ROOT = pathlib.Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
OWN_ENTRY_POINT = "sb3_hits_envs:register_envs"
HYPERPARAMETER_FILES = ["hac.yml", "hits.yml", "sac.yml"]


def run_python(code: str, python_path: pathlib.Path | str, cwd: pathlib.Path) -> subprocess.CompletedProcess:
    """Run ``python -c code`` with only ``python_path`` before the interpreter's own site-packages."""
    environment = {**os.environ, "PYTHONPATH": str(python_path)}
    return subprocess.run(
        [sys.executable, "-c", code], cwd=cwd, env=environment, capture_output=True, text=True, timeout=180
    )


def test_pyproject_declares_the_env_registration_function() -> None:
    assert PYPROJECT["project"]["entry-points"][ENV_PLUGIN_GROUP] == {"__root__": OWN_ENTRY_POINT}


def test_pyproject_lists_every_package_directory() -> None:
    # The package list is explicit (for the rl_zoo_hyperparams mapping): a new subpackage must be added to it.
    listed = set(PYPROJECT["tool"]["setuptools"]["packages"])
    found = {
        ".".join(init.parent.relative_to(ROOT).parts)
        for top in ("sb3_hits", "sb3_hits_envs")
        for init in (ROOT / top).rglob("__init__.py")
    }
    assert found | {"sb3_hits.rl_zoo_hyperparams"} == listed


def test_installed_project_declares_the_env_entry_point() -> None:
    # Reads the installed metadata: an install older than the entry point fails here (reinstall: pip install -e .).
    values = {plugin.value: plugin for plugin in entry_points(group=ENV_PLUGIN_GROUP)}
    assert OWN_ENTRY_POINT in values, f"not installed with the entry point (`pip install -e .`): {sorted(values)}"
    plugin = values[OWN_ENTRY_POINT]
    assert plugin.name == "__root__"
    assert plugin.dist is not None and plugin.dist.name == "sb3-hits"
    assert plugin.load() is sb3_hits_envs.register_envs


def test_register_envs_registers_every_env_with_its_entry_point() -> None:
    sb3_hits_envs.register_envs()  # idempotent: already registered on import
    for env_id, (entry_point, max_episode_steps) in sb3_hits_envs._ENVS.items():
        spec = gym.spec(env_id)
        assert spec.entry_point == f"sb3_hits_envs.{entry_point}"
        assert spec.max_episode_steps == max_episode_steps
        assert [wrapper.entry_point for wrapper in spec.additional_wrappers] == [
            "sb3_hits_envs.hierarchy_wrappers:HierarchyEpisodeEnd"
        ]


THIRD_PARTY_MODULE = """
import gymnasium as gym


def register_root():
    gym.register(id="ThirdPartyCartPole-v0", entry_point="gymnasium.envs.classic_control:CartPoleEnv")


def register_namespaced():
    gym.register(id="Pendulum-v0", entry_point="gymnasium.envs.classic_control:PendulumEnv")


def broken():
    raise RuntimeError("the plugin's own bug")
"""
THIRD_PARTY_ENTRY_POINTS = """[gymnasium.envs]
__root__ = third_party_envs:register_root
ThirdParty = third_party_envs:register_namespaced
Broken = third_party_envs:broken
ModuleOnly = third_party_envs
"""


def test_third_party_plugins_register_on_import_of_sb3_hits(tmp_path: pathlib.Path) -> None:
    site = tmp_path / "site"
    distribution = site / "third_party_envs-1.0.dist-info"
    distribution.mkdir(parents=True)
    (distribution / "METADATA").write_text("Metadata-Version: 2.1\nName: third-party-envs\nVersion: 1.0\n")
    (distribution / "entry_points.txt").write_text(THIRD_PARTY_ENTRY_POINTS)
    (site / "third_party_envs.py").write_text(THIRD_PARTY_MODULE)
    code = (
        "import warnings, gymnasium as gym\n"
        "with warnings.catch_warnings(record=True) as caught:\n"
        "    warnings.simplefilter('always')\n"
        "    import sb3_hits\n"
        "    sb3_hits.load_env_plugins()  # a second call runs nothing again\n"
        "print(gym.make('ThirdPartyCartPole-v0').unwrapped.__class__.__name__)\n"
        "print(gym.make('ThirdParty/Pendulum-v0').unwrapped.__class__.__name__)\n"
        "print('Pendulum-v0' in gym.registry)\n"
        "print(len([w for w in caught if 'Overriding' in str(w.message)]))\n"
        "for warning in caught:\n"
        "    if 'gymnasium.envs entry point' in str(warning.message): print(warning.message)\n"
    )
    result = run_python(code, os.pathsep.join([str(site), str(ROOT)]), tmp_path)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[:4] == ["CartPoleEnv", "PendulumEnv", "False", "0"]
    assert len(lines) == 6
    assert lines[4].startswith("The gymnasium.envs entry point `Broken = third_party_envs:broken` of third-party-envs ")
    assert lines[4].endswith("failed, its environments are not registered: RuntimeError: the plugin's own bug")
    assert "`ModuleOnly = third_party_envs` of third-party-envs names a module, not a function" in lines[5]


# ---------------------------------------------------------------------------------------------- the wheel
@pytest.fixture(scope="module")
def wheel_site(tmp_path_factory: pytest.TempPathFactory) -> pathlib.Path:
    """The project's wheel, built from a copy of the sources and unpacked as a site-packages folder."""
    source = tmp_path_factory.mktemp("source")
    shutil.copy(ROOT / "pyproject.toml", source)
    shutil.copy(ROOT / "README.md", source)
    tops = {name.split(".")[0] for name in PYPROJECT["tool"]["setuptools"]["packages"]}
    tops |= set(PYPROJECT["tool"]["setuptools"]["package-dir"].values())
    for top in tops:
        shutil.copytree(ROOT / top, source / top, ignore=shutil.ignore_patterns("__pycache__"))
    wheels = tmp_path_factory.mktemp("wheels")
    build = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(wheels)]
    result = subprocess.run([*build, str(source)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    (wheel,) = wheels.glob("sb3_hits-*.whl")
    site = tmp_path_factory.mktemp("site")
    with zipfile.ZipFile(wheel) as archive:
        archive.extractall(site)
    return site


def test_wheel_installs_the_hyperparameter_files_and_the_entry_point(wheel_site: pathlib.Path) -> None:
    assert sorted(path.name for path in (wheel_site / "sb3_hits" / "rl_zoo_hyperparams").iterdir()) == (
        HYPERPARAMETER_FILES
    )
    (metadata,) = wheel_site.glob("sb3_hits-*.dist-info")
    assert f"[{ENV_PLUGIN_GROUP}]\n__root__ = {OWN_ENTRY_POINT}\n" in (metadata / "entry_points.txt").read_text()


def test_wheel_finds_its_files_and_resolves_env_ids_through_the_entry_point(wheel_site: pathlib.Path) -> None:
    code = (
        "import sys, gymnasium as gym, sb3_hits\n"
        "from sb3_hits import HiTS\n"
        "from sb3_hits.cli import HYPERPARAMS_DIR\n"
        "print(HYPERPARAMS_DIR)\n"
        "print(sys.modules['sb3_hits_envs'].__file__)\n"
        "print(gym.make('Platforms-v1').unwrapped.__class__.__name__)\n"
        "model = HiTS('MultiInputPolicy', 'MomentumGate-v1', learner_kwargs=dict(buffer_size=100))\n"
        "print(model.env.get_attr('spec')[0].id)\n"
    )
    result = run_python(code, wheel_site, wheel_site.parent)
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == [
        str(wheel_site / "sb3_hits" / "rl_zoo_hyperparams"),
        str(wheel_site / "sb3_hits_envs" / "__init__.py"),
        "PlatformsEnv",
        "MomentumGate-v1",
    ]


@pytest.mark.slow
def test_wheel_command_line_trains_with_its_hyperparameter_file(wheel_site: pathlib.Path) -> None:
    pytest.importorskip("rl_zoo3")
    work = wheel_site.parent / "cli_run"
    work.mkdir()
    train = "import sys; from sb3_hits.cli import main; sys.exit(main(sys.argv[1:]))"
    arguments = ["train", "--algo", "hits", "--env", "MomentumGate-v1", "-n", "300", "-f", "logs"]
    arguments += ["-params", "gradient_steps:0.05", "batch_size:32", "buffer_size:5000"]
    environment = {**os.environ, "PYTHONPATH": str(wheel_site)}
    command = [sys.executable, "-c", train, *arguments]
    result = subprocess.run(command, cwd=work, env=environment, capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stderr
    assert (work / "logs" / "hits" / "MomentumGate-v1_1" / "MomentumGate-v1.zip").is_file()
