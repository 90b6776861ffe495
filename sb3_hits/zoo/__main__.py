"""
rl-zoo's own scripts with HiTS and HAC registered:

    python -m sb3_hits.zoo train --algo hits --env Drawbridge-v1 \\
        --conf-file rl_zoo_hyperparams/hits.yml [any other rl_zoo3.train argument]
    python -m sb3_hits.zoo enjoy --algo hits --env Drawbridge-v1 -f logs

Everything after the script name is handed to ``rl_zoo3.train`` / ``rl_zoo3.enjoy`` unchanged. ``train`` runs
with :class:`~sb3_hits.zoo.HierarchyExperimentManager` in place of rl-zoo's manager, so entries are checked,
hierarchies are evaluated at their subgoal budget and ``-optimize`` uses the project's samplers. The envs of every
installed package that declares the ``gymnasium.envs`` entry point (``sb3_hits_envs`` among them) are registered by
``import sb3_hits``; ``--gym-packages`` imports others.
"""

from __future__ import annotations

import sys

SCRIPTS = ("train", "enjoy")


def main(argv: list[str] | None = None) -> None:
    """
    Run an rl-zoo script.

    :param argv: ``[script, *arguments]`` (default: the command line)
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in SCRIPTS:
        raise SystemExit(f"usage: python -m sb3_hits.zoo {{{','.join(SCRIPTS)}}} [rl_zoo3 arguments ...]")
    import torch as th

    import sb3_hits.zoo  # noqa: F401  (registers the algorithms before rl-zoo builds its parser, and the envs)

    # Small networks: one thread is fastest, and machines are shared. `--num-threads` still overrides it.
    th.set_num_threads(1)
    script, arguments = argv[0], argv[1:]
    sys.argv = [f"python -m sb3_hits.zoo {script}", *arguments]
    if script == "train":
        import rl_zoo3.train

        from sb3_hits.zoo.experiment import HierarchyExperimentManager

        # rl_zoo3.train builds its manager from this module-level name.
        rl_zoo3.train.ExperimentManager = HierarchyExperimentManager  # type: ignore[misc]
        rl_zoo3.train.train()
    else:
        import rl_zoo3.enjoy

        rl_zoo3.enjoy.enjoy()


if __name__ == "__main__":
    main()
