"""The MuJoCo world, built on :mod:`vsplan`: scene, camera motion, rendering, detection, episodes.

Importing it changes nothing in the environment: the OpenGL backend is chosen when the first
renderer is made (:mod:`vsplan_sim.render`: ``MUJOCO_GL``, EGL when unset). MuJoCo itself is imported
here first, so that a MuJoCo that cannot load (a bad ``MUJOCO_GL``, a missing system library)
is one :class:`~vsplan.errors.DependencyError`, not a traceback from deep inside it.
"""

import os

from vsplan.errors import DependencyError

try:
    import mujoco  # noqa: F401
except Exception as e:
    gl = os.environ.get("MUJOCO_GL")
    setting = f" with MUJOCO_GL={gl}" if gl else ""
    hint = " (osmesa also needs PYOPENGL_PLATFORM=osmesa)" if gl == "osmesa" else ""
    raise DependencyError(f"MuJoCo could not be loaded{setting}{hint}: {type(e).__name__}: {e}") from None
