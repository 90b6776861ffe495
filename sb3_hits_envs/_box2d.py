"""The Box2D import shared by the envs that run on the original's physics engine."""

from __future__ import annotations

from typing import Any


def import_box2d(env_id: str) -> Any:
    """
    Import pybox2d's ``Box2D`` module, or explain how to install it.

    :param env_id: the env that needs it (named in the error)
    :return: the ``Box2D`` module
    """
    try:
        import Box2D
    except ImportError as error:
        raise ImportError(
            f"{env_id} needs the Box2D physics engine: install it with `pip install box2d` "
            '(or `pip install -e ".[envs]"`).'
        ) from error
    return Box2D
