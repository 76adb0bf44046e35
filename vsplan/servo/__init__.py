"""Visual servoing: interaction matrices, control laws and the feature observer.

The desired-feature trajectories a plan gives are :mod:`vsplan.planning.trajectory`.

Conventions (ViSP's and Chaumette & Hutchinson's):

- Features ``s`` are normalized image coordinates ``xy`` of the target points, stacked as
  ``[x_1, y_1, x_2, y_2, ...]``; the error is ``e = s - s_star``.
- The camera velocity ``v = [vx, vy, vz, wx, wy, wz]`` is the camera's twist in its own frame
  (x right, y down, z forward) [m/s, rad/s]; the camera moves as ``T_wc <- T_wc exp(v dt)``.
- ``ds/dt = L v`` with ``L`` the interaction matrix (2N, 6).
"""

from vsplan.servo.control import damped_times, ibvs_velocity, pbvs_velocity, saturate, saturation_scale
from vsplan.servo.interaction import image_velocity, interaction_matrix, point_interaction
from vsplan.servo.observer import FeatureObserver

__all__ = [
    "FeatureObserver",
    "damped_times",
    "ibvs_velocity",
    "image_velocity",
    "interaction_matrix",
    "pbvs_velocity",
    "point_interaction",
    "saturate",
    "saturation_scale",
]
