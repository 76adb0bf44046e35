"""MJCF files of the simulated scenes (package data, found with importlib.resources)."""
