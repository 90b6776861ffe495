"""What every environment of this package shares: the hook through which algorithms show their subgoal."""

from __future__ import annotations

import numpy as np


class SubgoalRenderMixin:
    """
    Lets an algorithm tell the environment which (timed) subgoal the lower level pursues, so that
    ``render()`` can draw it.

    The hierarchical algorithms call ``env.unwrapped.show_subgoal(subgoal, delta_t)`` whenever a new subgoal
    is emitted and the env renders. ``delta_t`` is the time until the subgoal is due (``None`` for a subgoal
    without time, as in HAC); the env counts it down by one per ``step``.
    """

    _shown_subgoal: np.ndarray | None = None
    _shown_subgoal_time_left: float | None = None

    def show_subgoal(self, subgoal: np.ndarray | None, delta_t: float | None = None) -> None:
        """
        Set the subgoal that ``render()`` draws.

        :param subgoal: a point of the env's subgoal space, or ``None`` to draw nothing
        :param delta_t: env steps until the subgoal is due, or ``None`` for an untimed subgoal
        """
        self._shown_subgoal = None if subgoal is None else np.asarray(subgoal, dtype=np.float64).copy()
        self._shown_subgoal_time_left = None if delta_t is None else float(delta_t)

    def _tick_shown_subgoal(self) -> None:
        """Count the shown subgoal's time down by one env step (call once per ``step``)."""
        if self._shown_subgoal_time_left is not None:
            self._shown_subgoal_time_left -= 1.0

    def _clear_shown_subgoal(self) -> None:
        """Forget the shown subgoal (call in ``reset``)."""
        self._shown_subgoal = None
        self._shown_subgoal_time_left = None
