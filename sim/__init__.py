"""The MuJoCo world, built on :mod:`vsplan`: scene, camera motion, rendering, detection, episodes.

Importing it changes nothing in the environment: the OpenGL backend is chosen when the first
renderer is made (:mod:`vsplan_sim.render`: ``MUJOCO_GL``, EGL when unset). MuJoCo itself is imported
here first, so that a MuJoCo that cannot load (a bad ``MUJOCO_GL``, a missing system library)
is one :class:`~vsplan.errors.DependencyError`, not a traceback from deep inside it.
"""

import os

from vsplan.errors import DependencyError
from vsplan.lazy import lazy_names

try:
    import mujoco  # noqa: F401
except Exception as e:
    gl = os.environ.get("MUJOCO_GL")
    setting = f" with MUJOCO_GL={gl}" if gl else ""
    hint = " (osmesa also needs PYOPENGL_PLATFORM=osmesa)" if gl == "osmesa" else ""
    raise DependencyError(f"MuJoCo could not be loaded{setting}{hint}: {type(e).__name__}: {e}") from None

__all__ = ["EpisodeResult", "StepRecord", "load_scenario", "record_episode", "run_episode", "summary"]

#: Where each public name is defined (loaded on first use, PEP 562).
_HOMES = {
    "EpisodeResult": "vsplan_sim.records",
    "StepRecord": "vsplan_sim.records",
    "load_scenario": "vsplan_sim.teach",  # vsplan.load_scenario, teaching views given as images
    "record_episode": "vsplan_sim.record",
    "run_episode": "vsplan_sim.episode",
    "summary": "vsplan_sim.metrics",
}


__getattr__, __dir__ = lazy_names("vsplan_sim", _HOMES, globals(), __all__)
