"""Shared test setup: headless OpenGL through EGL unless MUJOCO_GL says otherwise (before MuJoCo loads)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
