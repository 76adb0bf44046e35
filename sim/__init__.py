"""The MuJoCo world, built on :mod:`vsplan`: scene, camera motion, rendering, detection, episodes."""
