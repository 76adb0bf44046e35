"""The MuJoCo world, built on :mod:`vsplan`: scene, camera motion, rendering, detection, episodes.

Offscreen OpenGL goes through EGL unless ``MUJOCO_GL`` says otherwise (set it to ``osmesa`` for
Mesa's pure software fallback when EGL is not available). This must happen before MuJoCo is
imported, so it is done here.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
