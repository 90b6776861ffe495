"""
rl-zoo integration of HiTS and HAC (``pip install "sb3-hits[zoo]"``).

Importing this package registers ``hits`` and ``hac`` in rl-zoo's ``ALGOS`` and their Optuna samplers in
``HYPERPARAMS_SAMPLER`` / ``HYPERPARAMS_CONVERTER``; ``sac`` (SAC+HER) is rl-zoo's own. rl-zoo's scripts check
``--algo`` before they import ``--gym-packages``, so they are run through ``python -m sb3_hits.zoo train ...``
(same arguments as ``python -m rl_zoo3.train``), which registers the algorithms first.
"""

from __future__ import annotations

try:
    import optuna  # noqa: F401
    import rl_zoo3  # noqa: F401
except ImportError as error:  # pragma: no cover - depends on the installation
    raise ImportError(f"sb3_hits.zoo needs rl_zoo3 and optuna ({error}): pip install 'sb3-hits[zoo]'") from error

from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER
from rl_zoo3.utils import ALGOS

from sb3_hits.zoo.evaluation import HierarchyEvalCallback, evaluate_model
from sb3_hits.zoo.experiment import HierarchyExperimentManager
from sb3_hits.zoo.hyperparams import HIERARCHICAL_ALGOS, PROJECT_ALGOS, ZooError, prepare_hyperparams
from sb3_hits.zoo.samplers import convert_level_params, sample_hac_params, sample_hits_params


def register() -> None:
    """Register HiTS and HAC (and their samplers) in rl-zoo's tables; idempotent."""
    ALGOS.update(HIERARCHICAL_ALGOS)
    HYPERPARAMS_SAMPLER.update(hits=sample_hits_params, hac=sample_hac_params)
    HYPERPARAMS_CONVERTER.update(hits=convert_level_params, hac=convert_level_params)


register()

__all__ = [
    "PROJECT_ALGOS",
    "HierarchyEvalCallback",
    "HierarchyExperimentManager",
    "ZooError",
    "evaluate_model",
    "prepare_hyperparams",
    "register",
]
