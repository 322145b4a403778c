"""Planner: lane tracking on the detected path (and, later, the lane state machine)."""
