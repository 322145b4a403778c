"""Offline data and learning: collection drives, automatic annotation, datasets and their
checks, the confidence calibration and the one-command adaptation to a new field."""
