"""
Bad inputs and the errors they get: the cases behind ``docs/bad_inputs.md`` and ``test_bad_inputs.py``.

    python tests/bad_inputs.py    # rewrite docs/bad_inputs.md from the cases

Each case is run by the test, which asserts its error type and message excerpt; another test checks that the
markdown table is the one these cases give, so the table and the tests cannot disagree.
"""

from __future__ import annotations

import dataclasses
import functools
import pathlib
import sys
import tempfile
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

TESTS = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(TESTS))
sys.path.insert(0, str(TESTS.parent / "benchmarks"))

from dynamic_goal_env import GateEnv, make_gate_env  # noqa: E402

TABLE = TESTS.parent / "docs" / "bad_inputs.md"
# Small levels that never train: the cases fail at the door, before any update.
SMALL = {"learner_kwargs": {"buffer_size": 500, "learning_starts": 10**9}}


@dataclasses.dataclass(frozen=True)
class Case:
    """
    One bad input.

    :param given: what the user does (markdown)
    :param run: does it (given the shared :class:`Files`)
    :param error: the exception class raised
    :param message: an excerpt of its message
    """

    given: str
    run: Callable[[Files], Any]
    error: type[Exception]
    message: str


class Files:
    """Saved models and buffers the loading cases use, made once, in a temporary folder."""

    def __init__(self, root: pathlib.Path) -> None:
        self.root = root

    @functools.cached_property
    def hits_zip(self) -> pathlib.Path:
        return self._save(hits(), "hits")

    @functools.cached_property
    def hac_zip(self) -> pathlib.Path:
        return self._save(hac(), "hac")

    @functools.cached_property
    def hac3_zip(self) -> pathlib.Path:
        return self._save(hac(n_levels=3), "hac3")

    @functools.cached_property
    def fast_sac_zip(self) -> pathlib.Path:
        from stable_baselines3 import HerReplayBuffer

        from sb3_hits import FastSAC

        model = FastSAC(
            "MultiInputPolicy", make_gate_env(gate=False), buffer_size=500, replay_buffer_class=HerReplayBuffer
        )
        return self._save(model, "fast_sac")

    @functools.cached_property
    def truncated_zip(self) -> pathlib.Path:
        path = self.root / "truncated.zip"
        path.write_bytes(self.hits_zip.read_bytes()[:4000])
        return path

    @functools.cached_property
    def hits_buffers(self) -> pathlib.Path:
        return self._save_buffers(hits(), "hits")

    @functools.cached_property
    def hac_buffers(self) -> pathlib.Path:
        return self._save_buffers(hac(), "hac")

    def _save(self, model: Any, name: str) -> pathlib.Path:
        model.save(self.root / f"{name}.zip")
        return self.root / f"{name}.zip"

    def _save_buffers(self, model: Any, name: str) -> pathlib.Path:
        model.save_replay_buffer(self.root / f"{name}_buffers.pkl")
        return self.root / f"{name}_buffers.pkl"


def hits(env: Any = None, **kwargs: Any) -> Any:
    """HiTS on the always-open gate env (small buffers, no training)."""
    from sb3_hits import HiTS

    return HiTS("MultiInputPolicy", env or make_gate_env(gate=False), **{"subgoal_budget": 2, **SMALL, **kwargs})


def hac(env: Any = None, **kwargs: Any) -> Any:
    """HAC on the always-open gate env (small buffers, no training)."""
    from sb3_hits import HAC

    return HAC("MultiInputPolicy", env or make_gate_env(gate=False), **{"subgoal_budget": 4, **SMALL, **kwargs})


class ScalarRewardGateEnv(GateEnv):
    """A gate env whose ``compute_reward`` gives one reward for a whole batch (not vectorised)."""

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        distance = float(np.abs(np.asarray(achieved_goal) - np.asarray(desired_goal)).max())
        return np.float32(-(distance >= 0.05))


class NaNAfter(gym.Wrapper):
    """Returns a NaN observation (or reward) from env step ``step`` of its life on."""

    def __init__(self, env: gym.Env, step: int, what: str) -> None:
        super().__init__(env)
        self.nan_step, self.what, self.steps = step, what, 0

    def step(self, action: Any) -> Any:
        observation, reward, terminated, truncated, info = self.env.step(action)
        self.steps += 1
        if self.steps >= self.nan_step:
            if self.what == "observation":
                observation = {**observation, "observation": np.full_like(observation["observation"], np.nan)}
            else:
                reward = float("nan")
        return observation, reward, terminated, truncated, info


def learn_with_nan(algorithm: Callable[..., Any], what: str, **kwargs: Any) -> None:
    """Train on an env that turns NaN at its 7th step."""
    env = gym.wrappers.TimeLimit(NaNAfter(GateEnv(gate=False), 7, what), max_episode_steps=40)
    algorithm(env, **kwargs).learn(20)


def evaluate_on_vec_env(files: Files) -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sb3_hits import HiTS
    from sb3_hits.evaluation import evaluate_hierarchy

    evaluate_hierarchy(HiTS.load(files.hits_zip), DummyVecEnv([lambda: make_gate_env(gate=False)]), 1)


def load(class_name: str, attribute: str, **kwargs: Any) -> Callable[[Files], Any]:
    """A case that loads one of the :class:`Files` with a class of sb3_hits."""

    def run(files: Files) -> Any:
        import sb3_hits

        return getattr(sb3_hits, class_name).load(getattr(files, attribute), **kwargs)

    return run


def load_buffers(make: Callable[[], Any], attribute: str) -> Callable[[Files], Any]:
    return lambda files: make().load_replay_buffer(getattr(files, attribute))


def second_writer(files: Files) -> None:
    import crash_safe

    lock = files.root / "run.lock"
    with crash_safe.run_lock(lock, "hits_seed0"), crash_safe.run_lock(lock, "hits_seed0"):
        pass


def pointer_to_a_missing_version(files: Files) -> None:
    import crash_safe
    import reproduce

    folder = files.root / "results" / "Env-v1" / "checkpoints" / "hits_seed0"
    folder.mkdir(parents=True, exist_ok=True)
    crash_safe.write_pointer(folder, crash_safe.Checkpoint("v000000001000-0a1b2c3d", 1000, 1, 1.0))
    reproduce.recover_checkpoint(folder)


def override(text: str) -> Callable[[Files], Any]:
    def run(files: Files) -> Any:
        import reproduce

        return reproduce.apply_overrides({"level_kwargs": [{}, {}]}, [text])

    return run


CASES = [
    # ---- argument types and values
    Case("`HiTS(..., subgoal_budget=\"abc\")` (CLI `-params subgoal_budget:abc`)",
         lambda files: hits(subgoal_budget="abc"),
         TypeError, "HiTS: subgoal_budget must be an int or None, got 'abc' (str): pass a number, not a string"),
    Case("`HiTS(..., subgoal_budget=2.5)`", lambda files: hits(subgoal_budget=2.5),
         TypeError, "HiTS: subgoal_budget must be an int or None, got 2.5 (float): it counts whole things"),
    Case("`HiTS(..., subgoal_budget=10.0)`", lambda files: hits(subgoal_budget=10.0),
         TypeError, "HiTS: subgoal_budget must be an int or None, got 10.0 (float): pass 10"),
    Case("`HiTS(..., subgoal_budget=0)`", lambda files: hits(subgoal_budget=0),
         ValueError, "subgoal_budget must be at least 1 (or None for no budget), got 0"),
    Case("`HiTS(..., delta_t_max=\"5\")`", lambda files: hits(delta_t_max="5"),
         TypeError, "HiTS: delta_t_max must be a number or None, got '5' (str)"),
    Case("`HiTS(..., delta_t_min=30, delta_t_max=20)`", lambda files: hits(delta_t_min=30, delta_t_max=20),
         ValueError, "delta_t_min must lie in [0, delta_t_max=20), got 30.0"),
    Case("`HiTS(..., deterministic_testing=\"yes\")`", lambda files: hits(deterministic_testing="yes"),
         TypeError, "HiTS: deterministic_testing must be True or False, got 'yes' (str)"),
    Case("`HiTS(..., testing_fraction=1.5)`", lambda files: hits(testing_fraction=1.5),
         ValueError, "testing_fraction must lie in [0, 1], got 1.5"),
    Case("`HiTS(..., high_reward=\"sparse\")`", lambda files: hits(high_reward="sparse"),
         ValueError, "high_reward must be 'goal' ((0 if the env goal is reached else -1), minus a cost per subgoal) "
         "or 'return'"),
    Case("`HiTS(..., train_freq=0)`", lambda files: hits(train_freq=0),
         ValueError, "train_freq must be a positive number of env steps"),
    Case("`HiTS(..., learner_kwargs=\"batch_size=64\")`", lambda files: hits(learner_kwargs="batch_size=64"),
         TypeError, "HiTS: learner_kwargs must be a dict of keyword arguments or None, got 'batch_size=64' (str)"),
    Case("`HiTS(..., high_kwargs=dict(batch_size=1.5))` (CLI `-params high_kwargs:\"dict(batch_size=1.5)\"`)",
         lambda files: hits(high_kwargs={"batch_size": 1.5}),
         TypeError, "level 1 (high) of HiTS: batch_size must be an int, got 1.5 (float): it counts whole things"),
    Case("`HiTS(..., learner_kwargs=dict(learning_rate=\"fast\"))`",
         lambda files: hits(learner_kwargs={"learning_rate": "fast"}),
         TypeError, "level 0 (low) of HiTS: learning_rate must be a number or a schedule"),
    Case("`HiTS(..., low_kwargs=dict(gamma=\"0.99\"))`", lambda files: hits(low_kwargs={"gamma": "0.99"}),
         TypeError, "level 0 (low) of HiTS: gamma must be a number, got '0.99' (str)"),
    Case("`HiTS(..., learner_kwargs=dict(ent_coef=\"auto_x\"))` (SB3's own error)",
         lambda files: hits(learner_kwargs={"ent_coef": "auto_x"}),
         ValueError, "level 0 (low) of HiTS: its learner refused ent_coef='auto_x': could not convert string to float"),
    Case("`HiTS(..., learner_kwargs=dict(policy_kwargs=dict(net_arch=\"abc\")))` (SB3's assertion)",
         lambda files: hits(learner_kwargs={"policy_kwargs": {"net_arch": "abc"}}),
         ValueError, "level 0 (low) of HiTS: its learner refused policy_kwargs={'net_arch': 'abc'}"),
    Case("`HiTS(..., learner_kwargs=dict(batchsize=64))` (misspelt)",
         lambda files: hits(learner_kwargs={"batchsize": 64}),
         TypeError, "Invalid keyword argument for level 0 (FastSAC)"),
    Case("`HiTS(..., learner_kwargs=dict(train_freq=4))`", lambda files: hits(learner_kwargs={"train_freq": 4}),
         ValueError, "`train_freq` cannot be set for level 0: the hierarchy trains its levels itself"),
    Case("`HiTS(..., high_kwargs=dict(gradient_steps=-2))`", lambda files: hits(high_kwargs={"gradient_steps": -2}),
         ValueError, "gradient_steps of level 1 must be a number of gradient steps per env step"),
    Case("`HiTS(..., low_kwargs=dict(uniform_warmup=\"no\"))`", lambda files: hits(low_kwargs={"uniform_warmup": "no"}),
         TypeError, "level 0 (low) of HiTS: uniform_warmup must be True or False, got 'no' (str)"),
    Case("`HAC(..., n_levels=1)`", lambda files: hac(n_levels=1),
         ValueError, "A hierarchy needs at least 2 levels, got n_levels=1"),
    Case("`HAC(..., n_levels=2.0)`", lambda files: hac(n_levels=2.0),
         TypeError, "HAC: n_levels must be an int, got 2.0 (float): pass 2"),
    Case("`HAC(..., top_reward=\"sum\")`", lambda files: hac(top_reward="sum"),
         ValueError, "top_reward must be 'goal' ((0 if the env goal is reached else -1), minus a cost per subgoal) "
         "or 'return'"),
    Case("`HAC(..., time_in_subgoal=1)`", lambda files: hac(time_in_subgoal=1),
         TypeError, "HAC: time_in_subgoal must be True or False, got 1 (int)"),
    # ---- envs
    Case("an env whose observation is not a goal Dict (`gym.make(\"Pendulum-v1\")`)",
         lambda files: hits(gym.make("Pendulum-v1")),
         ValueError, "Hierarchical agents need a goal-based environment"),
    Case("an env whose `compute_reward` returns one scalar for a batch of goals",
         lambda files: hits(gym.wrappers.TimeLimit(ScalarRewardGateEnv(gate=False), 40)),
         ValueError, "compute_reward(achieved_goal, desired_goal, info) returned shape () for a batch of 3 goals: "
         "it must return one reward per goal, shape (3,)"),
    Case("HiTS trained on an env that returns a NaN observation (at its 7th step)",
         lambda files: learn_with_nan(hits, "observation"),
         ValueError, "HiTS: env step 7 returned a non-finite observation['observation'] of env 0: [nan nan]"),
    Case("HAC (`top_reward=\"return\"`) trained on an env that returns a NaN reward (at its 7th step)",
         lambda files: learn_with_nan(hac, "reward", top_reward="return"),
         ValueError, "HAC: env step 7 returned a non-finite reward of env 0: nan"),
    Case("`evaluate_hierarchy(model, DummyVecEnv([...]), 1)`", evaluate_on_vec_env,
         TypeError, "evaluate_hierarchy runs one Gymnasium env (it ends each episode at the subgoal budget "
         "itself), got a DummyVecEnv of 1 env(s)"),
    # ---- saved models and buffers
    Case("`HAC.load(<a HiTS zip>)`", load("HAC", "hits_zip"),
         ValueError, "hits.zip holds a 2-level HiTS model, not HAC: load it with HiTS.load"),
    Case("`HiTS.load(<a HAC zip>)`", load("HiTS", "hac_zip"),
         ValueError, "hac.zip holds a 2-level HAC model, not HiTS: load it with HAC.load"),
    Case("`FastSAC.load(<a HiTS zip>)`", load("FastSAC", "hits_zip"),
         ValueError, "hits.zip holds a 2-level HiTS model, not a single FastSAC: load it with HiTS.load"),
    Case("`HiTS.load(<a FastSAC zip>)`", load("HiTS", "fast_sac_zip"),
         ValueError, "fast_sac.zip holds a single SB3 learner, not a HiTS hierarchy"),
    Case("`HAC.load(<a 3-level HAC zip>, n_levels=2)`", load("HAC", "hac3_zip", n_levels=2),
         ValueError, "hac3.zip holds a 3-level HAC; n_levels=2 was asked"),
    Case("`HiTS.load(<a zip cut short>)`", load("HiTS", "truncated_zip"),
         ValueError, "truncated.zip is not a whole saved model (File is not a zip file): the file was cut short"),
    Case("`HiTS.load(<zip>, env=\"MomentumGate-v2\")` (an id not registered; sb3_hits_envs ids need no import)",
         load("HiTS", "hits_zip", env="MomentumGate-v2"),
         gym.error.Error, "Environment version `v2` for environment `MomentumGate` doesn't exist. It provides "
         "versioned environments: [ `v1` ]"),
    Case("`HAC.load_replay_buffer(<HiTS buffers>)`", load_buffers(hac, "hits_buffers"),
         ValueError, "the buffer of level 0 stores HierarchicalReplayBuffer(observations achieved_goal (1,), "
         "desired_goal (1,), observation (2,), time_left (1,); actions (1,), timed goals), while level 0 of HAC"),
    Case("`HAC(n_levels=3).load_replay_buffer(<2-level HAC buffers>)`",
         load_buffers(lambda: hac(n_levels=3), "hac_buffers"),
         ValueError, "holds the replay buffers of ['level_0', 'level_1'], but HAC (3 levels) has "
         "['level_0', 'level_1', 'level_2']"),
    # ---- reproduction runs (benchmarks/reproduce.py)
    Case("a second `reproduce.py run` of a run that is being trained", second_writer,
         RuntimeError, "hits_seed0 is being written by process"),
    Case("a run whose pointer names a checkpoint that is gone", pointer_to_a_missing_version,
         FileNotFoundError, "names checkpoint v000000001000-0a1b2c3d, which is missing"),
    Case("`reproduce.py run ... --set subgoal_budget`", override("subgoal_budget"),
         ValueError, "Override 'subgoal_budget' is not KEY=VALUE (e.g. subgoal_budget=20)"),
    Case("`reproduce.py run ... --set level_kwargs.2.gamma=0.9`", override("level_kwargs.2.gamma=0.9"),
         ValueError, "'2' must index a list of 2 (0 to 1)"),
]  # fmt: skip


def shared_files() -> Files:
    """The :class:`Files` of this process (a fresh temporary folder)."""
    return _files()


@functools.cache
def _files() -> Files:
    return Files(pathlib.Path(tempfile.mkdtemp(prefix="bad_inputs_")))


def table() -> str:
    """The markdown page of :data:`CASES`."""
    lines = [
        "# Bad inputs and what they get",
        "",
        "Each row is a case of `tests/bad_inputs.py`, run by `tests/test_bad_inputs.py`, which asserts the error and",
        "the message excerpt shown (the full messages go on, e.g. with the fix). Regenerate this page with",
        "`python tests/bad_inputs.py`; a test checks that it matches the cases.",
        "",
        "| # | input | error | message (excerpt) |",
        "|---|---|---|---|",
    ]
    for number, case in enumerate(CASES, start=1):
        message = case.message.replace("|", "\\|")
        lines.append(f"| {number} | {case.given} | `{case.error.__name__}` | {message} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    TABLE.write_text(table())
    print(f"wrote {TABLE} ({len(CASES)} cases)")
