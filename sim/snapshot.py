"""The camera image of a scenario's taught view, as a file: ``vsplan snapshot``.

The rig is put at the ``initial`` or ``desired`` camera pose exactly as an episode teaches
there (:meth:`vsplan_sim.rigs.Rig.place`: an arm reaches it from its initial configuration), and the
eye image is rendered for people (with the backdrop; the detector finds the same markers in it,
:class:`vsplan_sim.render.SceneRenderer`). The PNG is written to a temporary file and renamed.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import mujoco
import numpy as np
from numpy.typing import NDArray

from vsplan.errors import OutputError, check_choice
from vsplan.io import atomic_write, check_suffix
from vsplan.settings.records import Scenario
from vsplan_sim.render import SceneRenderer
from vsplan_sim.rigs import make_rig
from vsplan_sim.scene import build_scene

__all__ = ["VIEWS", "render_view", "write_png"]

#: The views a scenario teaches.
VIEWS = ("initial", "desired")


def render_view(scenario: Scenario, view: str) -> NDArray[np.uint8]:
    """The eye image (H, W, 3) RGB of ``scenario`` at its ``view`` (``initial`` or ``desired``)."""
    check_choice("--view", view, VIEWS)
    scene = build_scene(scenario)
    data = mujoco.MjData(scene.model)
    rig = make_rig(scene, data, scenario)
    rig.place(scenario.T_wc_initial if view == "initial" else scenario.T_wc_desired)
    with SceneRenderer(scene) as renderer:
        return renderer.eye(data)


#: A snapshot is a PNG (lossless: a taught image's colours are what the detector reads).
PNG_SUFFIXES, PNG_FORMAT = (".png",), "the image is written as PNG"


def write_png(path: str | Path, image: NDArray[np.uint8]) -> None:
    """Write the RGB ``image`` to ``path`` (ending in ``.png``) as a PNG, atomically."""
    check_suffix(path, "image", PNG_SUFFIXES, PNG_FORMAT)
    ok, encoded = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    if not ok:
        raise OutputError(str(path), "OpenCV could not encode the image as PNG")
    atomic_write(path, lambda f: f.write(encoded.tobytes()))
