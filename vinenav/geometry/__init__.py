"""Geometry of the cameras and the ground: frames, the pinhole camera model and its
bird's-eye view, depth statistics, trajectories."""
