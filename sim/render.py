"""Offscreen rendering of the eye camera (and of an outside view, for videos) with OpenGL."""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from sim.scene import EYE, OUTSIDE, RIG_GROUP, Scene

__all__ = ["SceneRenderer"]


class SceneRenderer:
    """Renders RGB images (H, W, 3) uint8, rows top to bottom; close it (or use ``with``)."""

    def __init__(self, scene: Scene) -> None:
        self._renderer = mujoco.Renderer(scene.model, scene.camera.height, scene.camera.width)
        self._eye_option = mujoco.MjvOption()
        self._eye_option.geomgroup[RIG_GROUP] = 0  # the eye does not see its own rig
        self._outside_option = mujoco.MjvOption()
        self._outside_option.geomgroup[RIG_GROUP] = 1  # groups 3-5 are hidden by default
        self._eye = int(scene.model.camera(EYE).id)
        self._outside = int(scene.model.camera(OUTSIDE).id)

    def eye(self, data: mujoco.MjData) -> NDArray[np.uint8]:
        """The image of the eye camera."""
        self._renderer.update_scene(data, camera=self._eye, scene_option=self._eye_option)
        return self._renderer.render()

    def outside(self, data: mujoco.MjData) -> NDArray[np.uint8]:
        """The image of the outside camera (the rig is visible)."""
        self._renderer.update_scene(data, camera=self._outside, scene_option=self._outside_option)
        return self._renderer.render()

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
