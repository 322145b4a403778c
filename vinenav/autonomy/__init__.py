"""The autonomy core: the lane state machine (``supervisor``), the navigator that feeds it and
turns its actions into commands, the control law, the lane tracker, the RTK waypoint follower
and the gate on the low-cost GPS. Pure code on messages and numbers: no bus, no process."""
