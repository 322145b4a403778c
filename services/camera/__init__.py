"""The camera process publishing ``cams/<cam>/rgbd``: four RealSense D435 (``realsense.py``), or a
synthetic test pattern to check the pipeline without hardware (``testpattern.py``)."""
