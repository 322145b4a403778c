"""Camera sources publishing ``cams/<cam>/rgbd``: a synthetic test pattern (no hardware)."""
