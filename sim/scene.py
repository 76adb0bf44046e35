"""The MuJoCo scene of a scenario, built from ``models/scene.xml`` with ``MjSpec``.

Frames: MuJoCo's camera looks along its -z with y up; vsplan's (OpenCV's) looks along +z with y
down. The two differ by ``FLIP = diag(1, -1, -1)``: ``R_w,mujoco = R_wc @ FLIP``.

Intrinsics: the eye camera uses ``focalpixel = (fx, fy)``, ``sensorsize`` and ``resolution =
(W, H)`` (``focalpixel`` needs both, and the resolution must equal the render size), and
``principalpixel = -(cx + 0.5 - W/2, cy + 0.5 - H/2)``: MuJoCo counts the principal offset from
the image centre with the opposite sign to OpenCV's, and its pixel centres sit at half-integer
coordinates where OpenCV's sit at integers (``tests/test_render.py`` checks this to 0.1 px).
The offscreen buffer (default 640x480) is set to the image size. MuJoCo cannot render a skewed
pixel grid, so a scenario with ``skew != 0`` is refused.

Targets: one emissive sphere per target point, or for an AprilTag (``[target] apriltag``) a
4 mm plate whose front face (the target frame's plane ``z = 0``, facing ``+z``) shows the tag
drawn by OpenCV in a white border, top row toward ``+y`` (:mod:`vsplan.target`).

Rigs: the free camera is the mocap body ``camera_rig`` of ``models/scene.xml`` and the model's
time step is the control period. An arm scenario (``[robot] model``) instead attaches the arm of
``models/<model>.xml`` at ``T_wb`` (names prefixed ``arm/``) and mounts the eye camera on its
flange at the hand-eye transform ``T_fc``, with a site ``eye_site`` carrying the OpenCV camera
axes (the frame the differential IK moves); MuJoCo then integrates the arm's dynamics in
``substeps`` physics steps of at most ``PHYSICS_STEP_S`` per control period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources

import mujoco
import numpy as np
from numpy.typing import NDArray

from vsplan.camera import Camera
from vsplan.colors import marker_colors
from vsplan.errors import DependencyError, InputError
from vsplan.poses import Pose
from vsplan.rotations import look_at, to_quat_wxyz
from vsplan.settings.records import Scenario
from vsplan.target import AprilTag
from vsplan_sim.apriltag import tag_image

__all__ = [
    "FLIP",
    "MUJOCO_MIN_VERSION",
    "RIG_GROUP",
    "SCENERY_GROUP",
    "Scene",
    "build_scene",
    "marker_colors",
    "mujoco_quat",
    "require_mujoco",
]

Array = NDArray[np.float64]

#: The oldest MuJoCo whose rendered images match K with the principal point set as below: with
#: 3.3.0 to 3.5.0 every feature of the render test is 19 px off (tests/test_render.py passes
#: from 3.6.0 on; measured for 3.3.0, 3.3.7, 3.5.0, 3.6.0, 3.7.0, 3.8.0, 3.12.0, 3.17.0, 4.0.x).
MUJOCO_MIN_VERSION = (3, 6, 0)

FLIP = np.diag([1.0, -1.0, -1.0])
EYE, OUTSIDE, RIG = "eye", "outside", "camera_rig"
#: The arm's names carry this prefix; ``EYE_SITE`` is the camera frame (OpenCV axes) on its flange.
ARM_PREFIX, EYE_SITE = "arm/", "eye_site"
#: The longest physics step of an arm scene [s]: the control period is split into substeps.
PHYSICS_STEP_S = 0.002
#: Marker colours are scaled by this so that lighting never saturates a channel (models/scene.xml).
MARKER_BRIGHTNESS = 0.7
#: Geom group of the camera rig's own geometry, hidden from the eye.
RIG_GROUP = 3
#: Geom group of the scenery (the backdrop): what a person sees, the detector does not need.
SCENERY_GROUP = 2


@dataclass(frozen=True, eq=False)
class Scene:
    """A compiled scene and what the simulator needs to know about it."""

    model: mujoco.MjModel
    camera: Camera
    points_o: Array  # (N, 3) [m] target model, object frame
    T_wo: Pose
    marker_radius: float  # [m]
    marker_rgb: NDArray[np.uint8]  # (N, 3), the colour of each point's marker
    outside_T_wc: Pose  # pose of the outside camera (OpenCV convention)
    outside_camera: Camera  # its intrinsics, for drawing into its image
    substeps: int = 1  # physics steps per control period (1: the kinematic free camera)
    apriltag: AprilTag | None = None  # the target is this tag (``points_o`` are its corners)

    @property
    def points_w(self) -> Array:
        return self.T_wo.transform(self.points_o)


def mujoco_quat(R_wc: Array) -> Array:
    """MuJoCo quaternion [w, x, y, z] of a body carrying a camera with OpenCV rotation ``R_wc``."""
    return to_quat_wxyz(np.asarray(R_wc) @ FLIP)


def require_mujoco(version: str | None = None) -> None:
    """Raise :class:`DependencyError` unless MuJoCo (``version``, default the installed one) is at
    least :data:`MUJOCO_MIN_VERSION`."""
    version = version or mujoco.__version__
    try:
        numbers = tuple(int(x) for x in version.split(".")[:3])
    except ValueError:
        numbers = (0,)
    if numbers < MUJOCO_MIN_VERSION:
        need = ".".join(map(str, MUJOCO_MIN_VERSION))
        raise DependencyError(
            f"mujoco {version} is installed, vsplan needs mujoco >= {need} (older versions place the "
            f"principal point differently, and rendered features are off): pip install 'mujoco>={need}'"
        )


def build_scene(scenario: Scenario) -> Scene:
    """The scene of ``scenario``: eye camera, target markers, backdrop and outside camera."""
    require_mujoco()
    cam = scenario.camera
    if cam.skew != 0.0:
        raise InputError(
            "camera.skew",
            cam.skew,
            "0: the MuJoCo renderer cannot show a skewed pixel grid",
            source=scenario.source,
        )
    spec = mujoco.MjSpec.from_string((resources.files("vsplan_models") / "scene.xml").read_text())
    substeps = math.ceil(scenario.servo.dt / PHYSICS_STEP_S - 1e-9) if scenario.robot.is_arm else 1
    spec.option.timestep = scenario.servo.dt / substeps
    if scenario.robot.is_arm:  # the servos' damping is stiff: integrated implicitly
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        _mount_arm(spec, scenario)
    spec.visual.global_.offwidth = max(cam.width, 1)
    spec.visual.global_.offheight = max(cam.height, 1)
    spec.stat.extent = 1.0  # znear, zfar of <map> are in units of the extent: 1 mm .. 100 m
    spec.stat.center = scenario.target_points_world.mean(axis=0)

    eye = spec.camera(EYE)
    size = np.array([cam.width, cam.height], dtype=float)
    eye.sensor_size = size * 1e-5  # any physical size: focal and principal are given in pixels
    eye.resolution = size
    eye.focal_pixel = [cam.fx, cam.fy]
    eye.principal_pixel = [-(cam.cx + 0.5 - cam.width / 2.0), -(cam.cy + 0.5 - cam.height / 2.0)]

    radius = scenario.marker_radius_m
    rgb = marker_colors(len(scenario.target_points))
    target = spec.body("target")
    target.pos = scenario.T_wo.t
    target.quat = to_quat_wxyz(scenario.T_wo.R)
    if scenario.apriltag is not None:
        _add_tag(spec, target, scenario.apriltag)
    else:
        _add_markers(spec, target, scenario.target_points, rgb, radius)

    _place_backdrop(spec, scenario)
    outside_T_wc = _outside_view(scenario)
    outside = spec.camera(OUTSIDE)
    outside.pos = outside_T_wc.t
    outside.quat = mujoco_quat(outside_T_wc.R)
    outside_camera = _fovy_camera(float(outside.fovy), cam.width, cam.height)

    if not scenario.robot.is_arm:
        rig = spec.body(RIG)
        rig.pos = scenario.T_wc_initial.t
        rig.quat = mujoco_quat(scenario.T_wc_initial.R)
    model = spec.compile()
    return Scene(
        model, cam, scenario.target_points.copy(), scenario.T_wo, radius, rgb, outside_T_wc, outside_camera,
        substeps, scenario.apriltag,
    )  # fmt: skip


def _add_markers(
    spec: mujoco.MjSpec, target: mujoco.MjsBody, points: Array, rgb: NDArray, radius: float
) -> None:
    """One emissive sphere of radius ``radius`` [m] at each of ``points`` (N, 3), of colour ``rgb``."""
    for k, (point, colour) in enumerate(zip(points, rgb, strict=True)):
        spec.add_material(
            name=f"marker{k}",
            rgba=[*(MARKER_BRIGHTNESS * colour / 255.0), 1.0],
            emission=1.0,
            specular=0.0,
            shininess=0.0,
        )
        target.add_geom(
            name=f"marker{k}", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[radius, 0, 0], pos=point,
            material=f"marker{k}", contype=0, conaffinity=0,
        )  # fmt: skip


#: Texels per cell of a tag's texture: a 36h11 plate is 10 cells, 640 x 640 texels; mipmaps
#: filter it where a texel is smaller than a pixel.
TAG_TEXELS_PER_CELL = 64
#: Grey levels of the tag's black and white: lit (at most 1.3 times, models/scene.xml), white stays below 255.
TAG_BLACK, TAG_WHITE = 15, 190
#: Thickness of the tag's plate [m]; its front face is the plane z = 0 of the target frame.
TAG_PLATE_THICKNESS_M = 0.004


def _add_tag(spec: mujoco.MjSpec, target: mujoco.MjsBody, tag: AprilTag) -> None:
    """The plate carrying ``tag``: a thin box whose front face (``z = 0``, facing ``+z``) shows
    the tag's texture (:func:`vsplan_sim.apriltag.tag_image`), top row toward ``+y``."""
    image = tag_image(tag, TAG_TEXELS_PER_CELL, TAG_BLACK, TAG_WHITE)
    texture = spec.add_texture(
        name="apriltag", type=mujoco.mjtTexture.mjTEXTURE_2D, width=image.shape[1], height=image.shape[0],
        nchannel=3,
    )  # fmt: skip
    texture.data = np.repeat(image[:, :, None], 3, axis=2).tobytes()
    spec.add_material(name="apriltag", textures=["", "apriltag"], emission=1.0, specular=0.0, shininess=0.0)
    half = 0.5 * tag.plate_size_m
    target.add_geom(
        name="apriltag", type=mujoco.mjtGeom.mjGEOM_BOX, size=[half, half, 0.5 * TAG_PLATE_THICKNESS_M],
        pos=[0.0, 0.0, -0.5 * TAG_PLATE_THICKNESS_M], material="apriltag", contype=0, conaffinity=0,
    )  # fmt: skip


def _mount_arm(spec: mujoco.MjSpec, scenario: Scenario) -> None:
    """Replace the free camera by the scenario's arm carrying the eye camera on its flange."""
    robot = scenario.robot
    T_fc = robot.T_fc
    housing = [spec.geom(name) for name in ("rig_body", "rig_lens")]
    flange_geoms = [
        (g.name, g.type, np.array(g.size), T_fc.t + (T_fc.R @ FLIP) @ np.array(g.pos)) for g in housing
    ]
    spec.delete(spec.body(RIG))
    arm = mujoco.MjSpec.from_string((resources.files("vsplan_models") / f"{robot.model}.xml").read_text())
    frame = spec.worldbody.add_frame(pos=robot.T_wb.t, quat=to_quat_wxyz(robot.T_wb.R))
    frame.attach_body(arm.body("link0"), ARM_PREFIX, "")
    flange = spec.body(ARM_PREFIX + "flange")
    flange.add_camera(name=EYE, pos=T_fc.t, quat=mujoco_quat(T_fc.R))
    flange.add_site(name=EYE_SITE, pos=T_fc.t, quat=to_quat_wxyz(T_fc.R), group=RIG_GROUP)
    for name, kind, size, pos in flange_geoms:
        flange.add_geom(
            name=name, type=kind, size=size, pos=pos, quat=mujoco_quat(T_fc.R), group=RIG_GROUP,
            material="rig" if name == "rig_body" else "lens", contype=0, conaffinity=0, mass=0.05,
        )  # fmt: skip


def _fovy_camera(fovy_deg: float, width: int, height: int) -> Camera:
    """The intrinsics MuJoCo gives a ``fovy`` camera (pixel centres shifted as in the module doc)."""
    f = 0.5 * height / np.tan(0.5 * np.radians(fovy_deg))
    return Camera(width, height, f, f, width / 2.0 - 0.5, height / 2.0 - 0.5)


def _place_backdrop(spec: mujoco.MjSpec, scenario: Scenario) -> None:
    """A grey board behind the target, facing the initial and desired cameras (omitted if it
    cannot face both)."""
    points = scenario.target_points_world
    centre = points.mean(axis=0)
    views = [scenario.T_wc_initial.t - centre, scenario.T_wc_desired.t - centre]
    normal = sum(v / np.linalg.norm(v) for v in views)
    backdrop = spec.geom("backdrop")
    if np.linalg.norm(normal) < 1e-6:
        spec.delete(backdrop)
        return
    normal = normal / np.linalg.norm(normal)
    extent = float(np.linalg.norm(points - centre, axis=1).max())
    behind = float(max(0.0, -((points - centre) @ normal).min())) + 1.5 * extent + 0.05
    if min(v @ normal for v in views) <= -behind + 0.05:
        spec.delete(backdrop)
        return
    half = 3.0 * max(float(np.linalg.norm(v)) for v in views) + behind
    backdrop.size = [half, half, 0.005]
    backdrop.pos = centre - behind * normal
    z = normal
    x = np.cross([0.0, 0.0, 1.0], z) if abs(z[2]) < 0.9 else np.cross([1.0, 0.0, 0.0], z)
    x = x / np.linalg.norm(x)
    backdrop.quat = to_quat_wxyz(np.column_stack([x, np.cross(z, x), z]))


def _outside_view(scenario: Scenario) -> Pose:
    """A camera that sees the target and both ends of the camera path, from the cameras' side,
    to one side and above."""
    target = scenario.target_points_world.mean(axis=0)
    c0, c1 = scenario.T_wc_initial.t, scenario.T_wc_desired.t
    seen = [target, c0, c1]
    if scenario.robot.is_arm:  # the arm too: its base and its shoulder
        base = scenario.robot.T_wb
        seen += [base.t, base.t + base.R @ np.array([0.0, 0.0, 1.0])]
    centre = np.mean(seen, axis=0)
    spread = max(float(np.linalg.norm(p - centre)) for p in seen) + 0.3
    view = 0.5 * (c0 + c1) - target
    view = view / max(float(np.linalg.norm(view)), 1e-9)
    up = np.array([0.0, 0.0, 1.0])
    side = np.cross(view, up)
    side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-6 else np.array([1.0, 0.0, 0.0])
    direction = view + 0.8 * side + 0.6 * up
    position = centre + 1.9 * spread * direction / np.linalg.norm(direction)
    if abs(np.cross(centre - position, up)).max() < 1e-6:
        up = np.array([0.0, 1.0, 0.0])
    return Pose(look_at(position, centre, up), position)
