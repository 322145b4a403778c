"""The ``path/<cam>`` message of one frame's detected path, as perception publishes it (and the
in-process runs build it): the path in image and in base_link, its heading, offset, confidence
and calibration, and for the side cameras the depth statistic of the turning point."""

from __future__ import annotations

import numpy as np

from schemas import DetectedPath
from vinenav.geometry.depth import side_near_fraction, side_structure_fraction

SIDE_CAMERAS = ("left", "right")  # they give the turning point (depth) and see lanes from the headland


def path_message(cam: str, frame, path, depth: np.ndarray | None = None, model=None) -> DetectedPath:
    """``depth`` (a side camera's, with its ``CameraModel`` as ``model``): the turning-point
    statistics, near share and structure share, are measured on it."""
    near = side_near_fraction(depth) if depth is not None else 0.0
    structure = side_structure_fraction(depth, model) if depth is not None and model is not None else None
    return DetectedPath(near_fraction=near, structure_fraction=structure, stamp_ns=frame.stamp_ns, frame_id=path.frame, camera=cam, ref_stamp_ns=frame.stamp_ns,
                        u_px=np.round(path.u_px, 2).tolist(), v_px=np.round(path.v_px, 2).tolist(),
                        score=np.round(path.score, 4).tolist(),
                        bev_x_m=np.round(path.bev[:, 0], 4).tolist() if path.found else [],
                        bev_y_m=np.round(path.bev[:, 1], 4).tolist() if path.found else [],
                        heading_rad=float(path.heading_rad), offset_m=float(path.offset_m),
                        confidence=float(np.clip(path.confidence, 0, 1)), found=bool(path.found), valid=True,
                        curvature_1pm=float(path.curvature),
                        p_right=None if path.p_right is None else float(np.clip(path.p_right, 0, 1)),
                        floor=float(path.floor), slow_below=float(path.slow_below), reason=str(path.reason)[:400])
