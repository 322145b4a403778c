"""The simulated vineyard: spec -> MuJoCo world + field map, RGB-D cameras, GNSS, a Husky base."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must be set before mujoco loads
