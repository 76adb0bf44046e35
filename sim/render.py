"""Offscreen rendering of the eye camera (and of an outside view, for videos) with OpenGL.

The OpenGL context is chosen here, when the first renderer is made, from ``MUJOCO_GL``:
``egl`` (headless, the default when ``MUJOCO_GL`` is unset), ``osmesa`` (Mesa's pure software
fallback) or ``glfw`` (a hidden window, needs a display). ``MUJOCO_GL`` is only read: MuJoCo
picks its own default context class when it is imported, and vsplan does not use it.

Threads: Mesa's software rasterizer (llvmpipe) starts one worker thread per core
(``LP_NUM_THREADS``). For images this small they cost more than they give, and on a 2-core
machine they compete with the loop's own work: measured in one run, a bare frame took 1.86 ms
with them and 1.12 ms without, and a whole control step of ``paper`` 5.74 ms against 3.88 ms
(``scripts/bench_loop.py``; the other parts of the step were slower too). So unless the user
set it, ``LP_NUM_THREADS=0`` (rasterize in the calling thread) is set before the first context
is made (Mesa reads it then); it changes nothing in the images.

Images are RGB (H, W, 3) uint8, rows top to bottom (OpenGL reads them bottom to top).

Renderers in several threads or processes: each has its own context, current in the thread that
made it (a video's frames are drawn by a worker process from a copy of the state,
:data:`RENDER_STATE`: the same model and state give the same pixels in any context, tested).

Interrupts: the GL contexts are driven through PyOpenGL's ctypes bindings, and ctypes turns an
exception raised while it converts arguments, a ``KeyboardInterrupt`` included, into
``ctypes.ArgumentError`` (seen once in five CI runs, as a traceback instead of ``vsplan:
interrupted``). So every call into the context (create, make current, free) runs with
interrupts deferred, and a frame makes its context current only when another one was.
"""

from __future__ import annotations

import importlib
import os
import threading
import time
import warnings

import cv2
import mujoco
import numpy as np
from numpy.typing import NDArray

from vsplan.errors import DependencyError, check_choice
from vsplan.io import deferred_interrupts
from vsplan_sim.scene import EYE, OUTSIDE, RIG_GROUP, SCENERY_GROUP, Scene

__all__ = [
    "RENDER_STATE", "SceneRenderer", "floor_frame_ms", "gl_backend", "render_state", "set_render_state",
    "window_draws",
]  # fmt: skip

#: MUJOCO_GL values and the MuJoCo module of each context class.
GL_BACKENDS = {"egl": "mujoco.egl", "osmesa": "mujoco.osmesa", "glfw": "mujoco.glfw"}
DEFAULT_GL = "egl"


def gl_backend() -> str:
    """The OpenGL backend ``MUJOCO_GL`` names (``egl`` when unset), or :class:`InputError`."""
    name = os.environ.get("MUJOCO_GL", "").strip().lower() or DEFAULT_GL
    return check_choice("MUJOCO_GL", name, tuple(GL_BACKENDS))


#: Mesa's llvmpipe worker threads, unless the user set LP_NUM_THREADS (module docstring).
LLVMPIPE_THREADS = "0"


#: What each backend needs on the machine, for the error when it cannot make a context.
GL_NEEDS = {
    "egl": "libEGL and Mesa's OpenGL (Debian: libegl1 libgl1)",
    "osmesa": "libOSMesa (Debian: libosmesa6)",
    "glfw": "a display (DISPLAY or WAYLAND_DISPLAY) and libGL (Debian: libgl1); headless, use MUJOCO_GL=egl",
}


def _contexts(width: int, height: int, model: mujoco.MjModel):
    """The OpenGL context of ``gl_backend()`` (current) and MuJoCo's context in it, or one
    :class:`DependencyError` that names the backend and what it needs. Warnings the backend
    gives on the way (GLFW warns of a missing display, then fails later) name the cause."""
    name = gl_backend()
    os.environ.setdefault("LP_NUM_THREADS", LLVMPIPE_THREADS)
    gl = None
    with warnings.catch_warnings(record=True) as warned:
        warnings.simplefilter("always")
        try:  # MuJoCo's backend module itself may refuse (PYOPENGL_PLATFORM set to another)
            gl_class = importlib.import_module(GL_BACKENDS[name]).GLContext
            gl = gl_class.__new__(gl_class)
            gl.__init__(width, height)
            gl.make_current()
            return gl, mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
        except Exception as e:  # a missing library or display: ImportError, OSError, FatalError ...
            if gl is not None:
                gl.free = lambda: None  # a half-made context cannot free itself (its __del__ calls this)
            cause = str(warned[0].message) if warned else f"{type(e).__name__}: {e}"
    raise DependencyError(
        f"no OpenGL context through {name} (MUJOCO_GL={name}): {cause.strip()}; it needs {GL_NEEDS[name]}"
    )


#: Windows of the detector's frame are drawn through their part of the camera's frustum, in a
#: buffer of this side [px], when they need at most :data:`MAX_WINDOW_DRAWS` draws and each fits:
#: llvmpipe's cost of a frame grows faster than its pixels (an empty 512 x 512 frame 0.44 ms,
#: 256 x 256 0.05 ms, in one run), and four windows drawn alone took 0.34 ms against 0.64 ms for
#: the whole frame read in the same windows (``paper``, this project's machine). A draw costs
#: about the same at any size up to the buffer's (a 22 x 22 window 50 us, 128 x 128 45 us; its
#: read-back 6 and 26 us, in one run), so windows whose bounding box fits the buffer are drawn
#: together (:func:`window_draws`) and cut from it.
WINDOW_BUFFER_PX = 128
MAX_WINDOW_DRAWS = 6


class SceneRenderer:
    """Renders the eye camera and the outside camera of ``scene``; close it (or use ``with``).

    Two eye views: :meth:`eye`, the image for people (figures, snapshots), shows the scenery (the
    backdrop, :data:`vsplan_sim.scene.SCENERY_GROUP`); :meth:`draw_eye`, the detector's frame, does
    not. The markers' pixels, and so every detection, are the same in both (the detector ignores
    unsaturated pixels; no multisampling blends the edges; ``tests/test_render.py``), and the
    software renderer draws a frame without a board filling it in half to two thirds of the time
    (1.55 against 2.96 ms and 1.72 against 2.47 ms, in two runs).
    Renderers are used from the thread that made them."""

    #: The GL context current in each thread (a renderer is used by the thread that made it).
    _current = threading.local()

    def __init__(self, scene: Scene) -> None:
        model = scene.model
        self._model = model
        self._width, self._height = scene.camera.width, scene.camera.height
        with deferred_interrupts():
            self._gl, self._context = _contexts(self._width, self._height, model)
            SceneRenderer._current.gl = self._gl
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._context)
        self._scene = mujoco.MjvScene(model, maxgeom=max(100, 2 * model.ngeom))
        self._rect = mujoco.MjrRect(0, 0, self._width, self._height)
        self._eye_option = mujoco.MjvOption()
        self._eye_option.geomgroup[RIG_GROUP] = 0  # the eye does not see its own rig
        self._eye_option.geomgroup[SCENERY_GROUP] = 0  # nor, for the detector, the scenery
        self._view_option = mujoco.MjvOption()
        self._view_option.geomgroup[RIG_GROUP] = 0
        self._outside_option = mujoco.MjvOption()
        self._outside_option.geomgroup[RIG_GROUP] = 1  # groups 3-5 are hidden by default
        self._eye = self._fixed_camera(int(model.camera(EYE).id))
        self._outside = self._fixed_camera(int(model.camera(OUTSIDE).id))
        self._upside_down = np.empty((self._height, self._width, 3), dtype=np.uint8)
        self._windows = self._window_context(model)  # None: images this small are drawn whole

    def _window_context(self, model: mujoco.MjModel) -> mujoco.MjrContext | None:
        """A second MuJoCo context in the same OpenGL context whose offscreen buffer is
        :data:`WINDOW_BUFFER_PX` square (MuJoCo sizes it from the model's ``offwidth`` and
        ``offheight``, set for the call and put back)."""
        if max(self._width, self._height) <= 2 * WINDOW_BUFFER_PX:
            return None
        size = model.vis.global_
        full = size.offwidth, size.offheight
        size.offwidth = size.offheight = WINDOW_BUFFER_PX
        try:
            with deferred_interrupts():
                context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
        finally:
            size.offwidth, size.offheight = full
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._context)
        return context

    def eye_windows(
        self, data: mujoco.MjData, windows: NDArray[np.int64]
    ) -> tuple[list[NDArray[np.uint8]], float, float] | None:
        """The detector's frame (no scenery) in ``windows`` (K, 4) ``[x0, y0, x1, y1]`` only
        (image coordinates, ``x1``, ``y1`` excluded), one array each, and the seconds spent
        drawing and reading. The windows are drawn in groups (:func:`window_draws`), each group's
        bounding box alone through its part of the camera's frustum (an off-axis frustum whose
        pixels are the box's pixels of the whole frame). The same pixels as the whole frame's up
        to one grey level of shading (the interpolation runs on other numbers), the same coverage
        (tested). ``None`` when they need more than :data:`MAX_WINDOW_DRAWS` draws, one is larger
        than :data:`WINDOW_BUFFER_PX` or one is empty (:meth:`draw_eye` and :meth:`read` then)."""
        boxes = np.asarray(windows).tolist()
        if self._windows is None or len(boxes) == 0:
            return None
        if any(
            not (0 < x1 - x0 <= WINDOW_BUFFER_PX and 0 < y1 - y0 <= WINDOW_BUFFER_PX)
            for x0, y0, x1, y1 in boxes
        ):
            return None
        draws = window_draws(boxes, WINDOW_BUFFER_PX)
        if len(draws) > MAX_WINDOW_DRAWS:
            return None
        start = time.perf_counter()
        self._update(data, self._eye, self._eye_option)
        cameras = list(self._scene.camera)
        if any(c.orthographic for c in cameras):
            return None
        whole = [(c.frustum_center, c.frustum_width, c.frustum_bottom, c.frustum_top) for c in cameras]
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._windows)
        crops: dict[int, NDArray[np.uint8]] = {}  # per window (every one is in a draw)
        reading = 0.0
        try:
            for (x0, y0, x1, y1), members in draws:
                for camera, frustum in zip(cameras, whole, strict=True):
                    self._window_frustum(camera, frustum, x0, y0, x1, y1)
                rect = mujoco.MjrRect(0, 0, x1 - x0, y1 - y0)
                mujoco.mjr_render(rect, self._scene, self._windows)
                begin = time.perf_counter()
                upside_down = np.empty((y1 - y0, x1 - x0, 3), dtype=np.uint8)
                mujoco.mjr_readPixels(upside_down, None, rect, self._windows)
                drawn = upside_down[::-1]
                for i in members:
                    a0, b0, a1, b1 = boxes[i]
                    crops[i] = drawn[b0 - y0 : b1 - y0, a0 - x0 : a1 - x0]
                reading += time.perf_counter() - begin
        finally:
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._context)
        return [crops[i] for i in range(len(boxes))], time.perf_counter() - start - reading, reading

    def _window_frustum(
        self, camera: mujoco.MjvGLCamera, whole: tuple[float, ...], x0: int, y0: int, x1: int, y1: int
    ) -> None:
        """Set ``camera``'s frustum (near-plane units) to the pixels ``[x0, x1) x [y0, y1)`` of
        the ``whole`` one ``(centre, half-width, bottom, top)`` (half-width 0: from the aspect)."""
        centre, half, bottom, top = whole
        if half == 0.0:
            half = 0.5 * (top - bottom) * self._width / self._height
        left, width, height = centre - half, 2.0 * half, top - bottom
        u0, u1 = left + width * x0 / self._width, left + width * x1 / self._width
        camera.frustum_center, camera.frustum_width = 0.5 * (u0 + u1), 0.5 * (u1 - u0)
        camera.frustum_top = top - height * y0 / self._height
        camera.frustum_bottom = top - height * y1 / self._height

    def _make_current(self) -> None:
        if getattr(SceneRenderer._current, "gl", None) is not self._gl:
            with deferred_interrupts():
                self._gl.make_current()
                SceneRenderer._current.gl = self._gl

    @staticmethod
    def _fixed_camera(camera_id: int) -> mujoco.MjvCamera:
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        camera.fixedcamid = camera_id
        return camera

    def eye(self, data: mujoco.MjData) -> NDArray[np.uint8]:
        """The image of the eye camera, with the scenery (for people)."""
        self._draw(data, self._eye, self._view_option)
        return self.read()

    def outside(self, data: mujoco.MjData, scale: float = 1.0) -> NDArray[np.uint8]:
        """The image of the outside camera (the rig is visible), drawn at ``scale`` of the image
        size: (round(scale H), round(scale W), 3); 0.5 gives a quarter of the pixels to
        rasterize, for videos, which resize it."""
        w, h = max(1, round(scale * self._width)), max(1, round(scale * self._height))
        self._draw(data, self._outside, self._outside_option, mujoco.MjrRect(0, 0, w, h))
        if (w, h) == (self._width, self._height):
            return self.read()
        small = np.empty((h, w, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(small, None, mujoco.MjrRect(0, 0, w, h), self._context)
        return cv2.flip(small, 0)

    def draw_eye(self, data: mujoco.MjData) -> None:
        """Draw the detector's frame of the eye camera (no scenery), to be read with :meth:`read`
        before anything else is drawn."""
        self._draw(data, self._eye, self._eye_option)

    def eye_frame(self, data: mujoco.MjData) -> NDArray[np.uint8]:
        """The detector's frame (no scenery) of ``data``'s state, drawn and read whole."""
        self.draw_eye(data)
        return self.read()

    def read(self, windows: NDArray[np.int64] | None = None) -> NDArray[np.uint8] | list[NDArray[np.uint8]]:
        """The frame last drawn: the whole image (H, W, 3), or only the pixels of ``windows``
        (K, 4) ``[x0, y0, x1, y1]`` (image coordinates, ``x1``, ``y1`` excluded), one array
        (y1 - y0, x1 - x0, 3) each. New arrays: the caller may keep them. The software renderer
        rasterizes the frame when it is first read; what reading costs beyond that grows with the
        pixels read (a whole 512 x 512 frame 0.93 ms, four 60 x 60 windows 0.65 ms, measured in
        one run), so a tracker reads its windows only."""
        if windows is None:
            mujoco.mjr_readPixels(self._upside_down, None, self._rect, self._context)
            return cv2.flip(self._upside_down, 0)
        crops = []
        for x0, y0, x1, y1 in windows:
            upside_down = np.empty((y1 - y0, x1 - x0, 3), dtype=np.uint8)
            rect = mujoco.MjrRect(int(x0), int(self._height - y1), int(x1 - x0), int(y1 - y0))
            mujoco.mjr_readPixels(upside_down, None, rect, self._context)
            crops.append(upside_down[::-1])
        return crops

    def _draw(
        self,
        data: mujoco.MjData,
        camera: mujoco.MjvCamera,
        option: mujoco.MjvOption,
        rect: mujoco.MjrRect | None = None,
    ) -> None:
        self._update(data, camera, option)
        mujoco.mjr_render(rect or self._rect, self._scene, self._context)

    def _update(self, data: mujoco.MjData, camera: mujoco.MjvCamera, option: mujoco.MjvOption) -> None:
        """The abstract scene of ``data`` seen by ``camera``, in this renderer's GL context."""
        if self._context is None:
            raise RuntimeError("the renderer is closed")
        self._make_current()
        mujoco.mjv_updateScene(
            self._model, data, option, None, camera, mujoco.mjtCatBit.mjCAT_ALL.value, self._scene
        )

    def close(self) -> None:
        if self._context is None:
            return
        with deferred_interrupts():
            self._make_current()
            if self._windows is not None:
                self._windows.free()
                self._windows = None
            self._context.free()
            self._context = None
            self._gl.free()
            SceneRenderer._current.gl = None

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


#: What a rendered image depends on: the joints and the mocap bodies (the free camera's rig).
RENDER_STATE = int(
    mujoco.mjtState.mjSTATE_QPOS | mujoco.mjtState.mjSTATE_MOCAP_POS | mujoco.mjtState.mjSTATE_MOCAP_QUAT
)


def window_draws(boxes: list[list[int]], size: int) -> list[tuple[list[int], list[int]]]:
    """Groups of the windows ``boxes`` ``[x0, y0, x1, y1]`` drawn together: each window joins the
    first group whose bounding box, with it, stays within ``size`` x ``size`` [px] (first fit,
    in order). Each group as its bounding box and the indices of its windows."""
    draws: list[tuple[list[int], list[int]]] = []
    for i, (x0, y0, x1, y1) in enumerate(boxes):
        for box, members in draws:
            u0, v0, u1, v1 = min(box[0], x0), min(box[1], y0), max(box[2], x1), max(box[3], y1)
            if u1 - u0 <= size and v1 - v0 <= size:
                box[:] = u0, v0, u1, v1
                members.append(i)
                break
        else:
            draws.append(([x0, y0, x1, y1], [i]))
    return draws


def render_state(model: mujoco.MjModel, data: mujoco.MjData) -> NDArray[np.float64]:
    """The state of ``data`` that images depend on (:data:`RENDER_STATE`), a new vector."""
    state = np.empty(mujoco.mj_stateSize(model, RENDER_STATE))
    mujoco.mj_getState(model, data, state, RENDER_STATE)
    return state


def set_render_state(model: mujoco.MjModel, data: mujoco.MjData, state: NDArray[np.float64]) -> None:
    """Put ``state`` (from :func:`render_state`) into ``data`` and compute the poses from it."""
    mujoco.mj_setState(model, data, state, RENDER_STATE)
    mujoco.mj_forward(model, data)


#: The floor a control step is measured against: a camera and four spheres, MuJoCo's defaults
#: (its headlight, no shadows) but for the offscreen size and no multisampling.
FLOOR_MJCF = """<mujoco>
  <visual><global offwidth="{w}" offheight="{h}"/><quality offsamples="0"/></visual>
  <worldbody>
    <camera name="eye" pos="0 0 1" fovy="45"/>
    <geom type="sphere" size="0.02" pos="-0.1 -0.1 0" rgba="1 0 0 1"/>
    <geom type="sphere" size="0.02" pos="0.1 -0.1 0" rgba="0 1 0 1"/>
    <geom type="sphere" size="0.02" pos="0.1 0.1 0" rgba="0 0 1 1"/>
    <geom type="sphere" size="0.02" pos="-0.1 0.1 0" rgba="1 1 0 1"/>
  </worldbody>
</mujoco>"""


def floor_frame_ms(width: int, height: int, frames: int = 300) -> NDArray[np.float64]:
    """The time [ms] of each of ``frames`` frames (after 20 not timed) of the bare scene of
    :data:`FLOOR_MJCF` at ``width`` x ``height`` through the same OpenGL backend as the loop:
    ``mjv_updateScene``, ``mjr_render`` and ``mjr_readPixels`` into a buffer, nothing else."""
    model = mujoco.MjModel.from_xml_string(FLOOR_MJCF.format(w=width, h=height))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with deferred_interrupts():
        gl, context = _contexts(width, height, model)
        SceneRenderer._current.gl = gl
    try:
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, context)
        scene, option = mujoco.MjvScene(model, maxgeom=100), mujoco.MjvOption()
        camera = SceneRenderer._fixed_camera(0)
        rect, pixels = mujoco.MjrRect(0, 0, width, height), np.empty((height, width, 3), dtype=np.uint8)
        times = []
        for k in range(frames + 20):
            start = time.perf_counter()
            mujoco.mjv_updateScene(model, data, option, None, camera, mujoco.mjtCatBit.mjCAT_ALL.value, scene)
            mujoco.mjr_render(rect, scene, context)
            mujoco.mjr_readPixels(pixels, None, rect, context)
            if k >= 20:
                times.append(time.perf_counter() - start)
    finally:
        with deferred_interrupts():
            context.free()
            gl.free()
            SceneRenderer._current.gl = None
    return 1e3 * np.array(times)
