"""vinenav: camera-only navigation for field robots in vineyards."""

__version__ = "0.1.0"
