"""
Environments registered through the ``gymnasium.envs`` entry-point group, which ``import sb3_hits`` loads.

Gymnasium 0.26–0.29 ran every entry point of this group when it was imported; Gymnasium 1.x dropped its plugin
loader (packages are imported by hand, or named in ids as ``"module:Env-v0"``), so ``import sb3_hits`` runs the
group itself: an env id given to HiTS or HAC, to ``sb3-hits`` or to rl-zoo's scripts through
``python -m sb3_hits.zoo`` resolves without importing the package that defines it. The protocol is Gymnasium's:

.. code-block:: toml

    [project.entry-points."gymnasium.envs"]
    __root__ = "my_package.registration:register_envs"  # ids registered as they are: "MyEnv-v0"
    MyNamespace = "my_package.registration:register_more"  # ids registered in a namespace: "MyNamespace/MyEnv-v0"

The value names a function called without arguments that calls ``gymnasium.register``.
"""

from __future__ import annotations

import contextlib
import warnings
from importlib.metadata import EntryPoint, entry_points

from gymnasium.envs.registration import namespace

ENV_PLUGIN_GROUP = "gymnasium.envs"
# Entry-point names that register in the root namespace (``__internal__`` is the name of Gym's first plugin system).
ROOT_NAMESPACE_NAMES = ("__root__", "__internal__")

# Entry points already run, so that loading twice does not register twice (Gymnasium warns on each override).
_loaded_plugins: set[tuple[str, str, str]] = set()


def _plugin_key(plugin: EntryPoint) -> tuple[str, str, str]:
    distribution = getattr(plugin, "dist", None)
    return (distribution.name if distribution is not None else "", plugin.name, plugin.value)


def _describe(plugin: EntryPoint) -> str:
    distribution = getattr(plugin, "dist", None)
    source = f" of {distribution.name}" if distribution is not None else ""
    return f"`{plugin.name} = {plugin.value}`{source}"


def run_env_plugin(plugin: EntryPoint) -> None:
    """
    Call one ``gymnasium.envs`` entry point's registration function, in the namespace its name gives.

    A plugin that fails is reported with a warning, not raised: a broken third-party package must not stop
    ``import sb3_hits``; its environments stay unregistered.

    :param plugin: the entry point
    """
    if plugin.attr is None:
        warnings.warn(
            f"The {ENV_PLUGIN_GROUP} entry point {_describe(plugin)} names a module, not a function: its "
            "environments are not registered. Point it at a function that registers them, e.g. "
            f'`{plugin.name} = "{plugin.value}:register_envs"`.',
            stacklevel=2,
        )
        return
    in_root = plugin.name in ROOT_NAMESPACE_NAMES
    context = contextlib.nullcontext() if in_root else namespace(plugin.name)
    with context:
        try:
            plugin.load()()
        except Exception as error:
            warnings.warn(
                f"The {ENV_PLUGIN_GROUP} entry point {_describe(plugin)} failed, its environments are not "
                f"registered: {type(error).__name__}: {error}",
                stacklevel=2,
            )


def load_env_plugins(group: str = ENV_PLUGIN_GROUP) -> None:
    """
    Run every entry point of the group once (each later call only runs the entry points not run yet).

    :param group: the entry-point group
    """
    for plugin in entry_points(group=group):
        key = _plugin_key(plugin)
        if key not in _loaded_plugins:
            _loaded_plugins.add(key)
            run_env_plugin(plugin)
