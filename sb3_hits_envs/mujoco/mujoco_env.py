"""
Shared machinery of the MuJoCo environments of this package (pendulum, UR5): model loading, stepping with
several physics steps per action, offscreen rendering and the translucent "ghost" that shows a subgoal.

The physics runs through the ``mujoco`` Python bindings directly (no ``gymnasium.envs.mujoco.MujocoEnv``):
that keeps a step at a single ``mj_step(model, data, nstep)`` call plus the observation.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

# MuJoCo picks its OpenGL backend when it is first imported. Without a display, GLFW cannot create a
# context, so default to EGL (headless GPU / Mesa) unless the user chose a backend.
if (
    sys.platform.startswith("linux")
    and "MUJOCO_GL" not in os.environ
    and not os.environ.get("DISPLAY")
    and not os.environ.get("WAYLAND_DISPLAY")
):
    os.environ["MUJOCO_GL"] = "egl"

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import logger

from sb3_hits_envs.core import SubgoalRenderMixin

ASSETS_DIR = Path(__file__).resolve().parent / "assets"

GHOST_SUBGOAL_RGBA = np.array([1.0, 0.55, 0.1, 0.35], dtype=np.float32)
GHOST_GOAL_RGBA = np.array([0.2, 0.9, 0.3, 0.3], dtype=np.float32)


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """
    Wrap angles to [-π, π).

    :param angle: angle(s) in radians
    :return: the wrapped angle(s), same shape
    """
    return np.mod(np.asarray(angle) + np.pi, 2.0 * np.pi) - np.pi


class MujocoRenderMixin(SubgoalRenderMixin):
    """
    Offscreen rendering of a MuJoCo env with translucent ghosts for goals and subgoals and a time bar for timed
    subgoals. The env provides ``model``, ``data``, ``render_mode``, ``metadata`` and calls
    :meth:`_init_rendering` in its constructor; subclasses draw their ghosts in :meth:`_add_scene_extras`.
    """

    model: mujoco.MjModel
    data: mujoco.MjData
    render_mode: str | None
    metadata: dict[str, Any]

    def _init_rendering(self, width: int, height: int, camera: str | mujoco.MjvCamera) -> None:
        """
        Set up the (lazily created) renderer.

        :param width: width of rendered frames in pixels
        :param height: height of rendered frames in pixels
        :param camera: name of an MJCF camera, or a free camera
        """
        if self.render_mode is not None and self.render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, got {self.render_mode!r}."
            )
        self.width = int(width)
        self.height = int(height)
        if isinstance(camera, str):
            camera_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
            if camera_id < 0:
                raise ValueError(f"The model has no camera named {camera!r}.")
            self._render_camera: int | mujoco.MjvCamera = camera_id
        else:
            self._render_camera = camera
        self._renderer: mujoco.Renderer | None = None
        self._ghost_data: mujoco.MjData | None = None
        # Geoms of moving bodies are the ones a ghost repeats (the world body's stand/floor stays).
        self._ghost_geom_ids = np.flatnonzero(self.model.geom_bodyid > 0)
        self._shown_subgoal_duration: float | None = None
        self._window: Any = None
        self._clock: Any = None

    # ----------------------------------------------------------------------------------------------- rendering
    def show_subgoal(self, subgoal: np.ndarray | None, delta_t: float | None = None) -> None:
        """
        Set the subgoal that ``render()`` draws (see :class:`SubgoalRenderMixin`).

        :param subgoal: a point of the subgoal space, or ``None``
        :param delta_t: env steps until the subgoal is due, or ``None`` for an untimed subgoal
        """
        super().show_subgoal(subgoal, delta_t)
        self._shown_subgoal_duration = None if delta_t is None else max(float(delta_t), 1.0)

    def render(self) -> np.ndarray | None:
        """
        Render the current state with the desired goal and the shown subgoal as translucent ghosts.

        :return: an ``(height, width, 3)`` uint8 frame for ``render_mode="rgb_array"``, else ``None``
        """
        if self.render_mode is None:
            logger.warn("render() was called without a render_mode; pass render_mode='rgb_array' or 'human'.")
            return None
        frame = self._render_frame()
        if self.render_mode == "human":
            self._show_in_window(frame)
            return None
        return frame

    def _make_renderer(self) -> mujoco.Renderer:
        """Create the offscreen renderer, with a clear error if no OpenGL backend works."""
        try:
            return mujoco.Renderer(self.model, height=self.height, width=self.width)
        except Exception as error:
            backend = os.environ.get("MUJOCO_GL", "glfw (default)")
            raise RuntimeError(
                f"MuJoCo could not create an offscreen OpenGL context with MUJOCO_GL={backend}: {error}. "
                "Headless rendering needs EGL (libEGL, set MUJOCO_GL=egl) or OSMesa (libOSMesa, set "
                "MUJOCO_GL=osmesa and PYOPENGL_PLATFORM=osmesa). MuJoCo fixes its backend when it is first imported: "
                "set the variable in the shell, or import sb3_hits_envs' MuJoCo envs before mujoco itself (they "
                "default to EGL without a display)."
            ) from error

    def _render_frame(self) -> np.ndarray:
        """Draw the scene plus the env's ghosts and the subgoal's time bar."""
        if self._renderer is None:
            self._renderer = self._make_renderer()
            self._ghost_data = mujoco.MjData(self.model)
        self._renderer.update_scene(self.data, camera=self._render_camera)
        self._add_scene_extras(self._renderer.scene)
        frame = self._renderer.render()
        return self._overlay(frame)

    def _add_scene_extras(self, scene: mujoco.MjvScene) -> None:
        """
        Add user geoms (ghosts of the goal and the shown subgoal) to the scene; overridden by subclasses.

        :param scene: the renderer's scene after ``update_scene``
        """

    def _add_ghost(self, scene: mujoco.MjvScene, qpos: np.ndarray, rgba: np.ndarray) -> None:
        """
        Add a translucent copy of every moving geom of the model, posed at joint positions ``qpos``.

        :param scene: the scene to add user geoms to
        :param qpos: joint positions of the ghost
        :param rgba: colour and opacity of the ghost
        """
        assert self._ghost_data is not None
        self._ghost_data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self._ghost_data)
        for geom_id in self._ghost_geom_ids:
            if scene.ngeom >= scene.maxgeom:
                return
            mujoco.mjv_initGeom(
                scene.geoms[scene.ngeom],
                int(self.model.geom_type[geom_id]),
                self.model.geom_size[geom_id],
                self._ghost_data.geom_xpos[geom_id],
                self._ghost_data.geom_xmat[geom_id],
                rgba,
            )
            scene.ngeom += 1

    @staticmethod
    def _add_geom(scene: mujoco.MjvScene, geom_type: int, size: np.ndarray, pos: np.ndarray, rgba: np.ndarray) -> None:
        """
        Add one axis-aligned user geom (e.g. the ghost of a point subgoal).

        :param scene: the scene to add the geom to
        :param geom_type: a ``mujoco.mjtGeom`` value
        :param size: geom size in MuJoCo's model convention
        :param pos: centre (3,)
        :param rgba: colour and opacity
        """
        if scene.ngeom >= scene.maxgeom:
            return
        mujoco.mjv_initGeom(scene.geoms[scene.ngeom], int(geom_type), size, pos, np.eye(3).ravel(), rgba)
        scene.ngeom += 1

    def _ghost_geom_jacobian(self, geom_name: str) -> tuple[np.ndarray, np.ndarray]:
        """
        Position and translational Jacobian of a geom's centre in the pose of the last ghost drawn.

        :param geom_name: name of the geom
        :return: position (3,) and Jacobian (3, nv)
        """
        assert self._ghost_data is not None
        geom_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, geom_name)
        mujoco.mj_comPos(self.model, self._ghost_data)  # mj_jac needs the com-based dof axes of this pose
        point = self._ghost_data.geom_xpos[geom_id].copy()
        jacobian = np.zeros((3, self.model.nv))
        mujoco.mj_jac(self.model, self._ghost_data, jacobian, None, point, int(self.model.geom_bodyid[geom_id]))
        return point, jacobian

    @staticmethod
    def _add_arrow(
        scene: mujoco.MjvScene, start: np.ndarray, end: np.ndarray, rgba: np.ndarray, width: float = 0.015
    ) -> None:
        """
        Add an arrow from ``start`` to ``end`` (e.g. a subgoal velocity).

        :param scene: the scene to add the arrow to
        :param start: start point (3,)
        :param end: tip (3,)
        :param rgba: colour
        :param width: shaft width
        """
        if scene.ngeom >= scene.maxgeom or np.linalg.norm(end - start) < 1e-6:
            return
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba)
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, width, start, end)
        scene.ngeom += 1

    def _overlay(self, frame: np.ndarray) -> np.ndarray:
        """
        Draw the time left of a timed subgoal as a bar and a number at the top of the frame.

        :param frame: rendered frame (modified in place)
        :return: the frame
        """
        if self._shown_subgoal is None or self._shown_subgoal_time_left is None:
            return frame
        time_left = max(self._shown_subgoal_time_left, 0.0)
        duration = self._shown_subgoal_duration or 1.0
        bar_end = round((self.width - 20) * min(time_left / duration, 1.0))
        frame[10:18, 10 : self.width - 10] = (60, 60, 60)
        frame[10:18, 10 : 10 + bar_end] = (255, 140, 25)
        from PIL import Image, ImageDraw  # lazy: only needed for timed subgoals on screen

        image = Image.fromarray(frame)
        draw = ImageDraw.Draw(image)
        text = f"subgoal due in {time_left:.0f} steps"
        draw.text((11, 23), text, fill=(0, 0, 0))
        draw.text((10, 22), text, fill=(255, 255, 255))
        return np.asarray(image).copy()

    def _show_in_window(self, frame: np.ndarray) -> None:
        """
        Show a frame in a pygame window (render_mode ``"human"``).

        :param frame: the frame to show
        """
        try:
            import pygame
        except ImportError as error:
            raise ImportError(
                "render_mode='human' shows frames with pygame: pip install pygame (or use 'rgb_array')."
            ) from error
        if self._window is None:
            if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
                # No screen to show a window on. SDL's fallback "offscreen" driver would share (and on quit
                # terminate) the process' EGL display that MuJoCo renders with; the dummy driver does not.
                os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
            pygame.display.init()
            self._window = pygame.display.set_mode((self.width, self.height))
            self._clock = pygame.time.Clock()
        surface = pygame.surfarray.make_surface(np.swapaxes(frame, 0, 1))
        self._window.blit(surface, (0, 0))
        pygame.event.pump()
        pygame.display.flip()
        self._clock.tick(self.metadata["render_fps"])

    def close(self) -> None:
        """Release the renderer and the window."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._window is not None:
            import pygame

            pygame.display.quit()
            self._window = None
        super().close()  # type: ignore[misc]  # the env class after the mixin (gym.Env, AntMazeEnv, ...)


class MujocoGoalEnv(MujocoRenderMixin, gym.Env):
    """
    Base class for a goal-based env on one MJCF model of ``assets/``.

    Subclasses define the spaces, ``reset``/``step`` and which ghosts ``_add_scene_extras`` draws.

    :param model_file: file name of the MJCF model in ``sb3_hits_envs/mujoco/assets``
    :param frame_skip: physics steps per env step (each action is held that long)
    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"``
    :param width: width of rendered frames in pixels
    :param height: height of rendered frames in pixels
    :param camera: name of the MJCF camera used for rendering
    """

    metadata: dict[str, Any] = {"render_modes": ["human", "rgb_array"], "render_fps": 50}

    def __init__(
        self,
        model_file: str,
        frame_skip: int,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        camera: str = "main",
    ) -> None:
        self.render_mode = render_mode
        self.model = mujoco.MjModel.from_xml_path(str(ASSETS_DIR / model_file))
        self.data = mujoco.MjData(self.model)
        self.frame_skip = int(frame_skip)
        self.dt = float(self.model.opt.timestep) * self.frame_skip
        self._init_rendering(width, height, camera)

    # ----------------------------------------------------------------------------------------------- physics
    def _simulate(self, ctrl: np.ndarray) -> None:
        """
        Hold ``ctrl`` for ``frame_skip`` physics steps (MuJoCo clamps it to the actuators' ctrlrange).

        :param ctrl: actuator controls
        """
        self.data.ctrl[:] = ctrl
        mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)

    def _set_state(self, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """
        Reset the simulation to a state at rest in time 0.

        :param qpos: joint positions
        :param qvel: joint velocities
        """
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel
        mujoco.mj_forward(self.model, self.data)
