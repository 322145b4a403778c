"""The planner process: the lane state machine (``vinenav planner --navigate``: the navigator of
``vinenav.autonomy`` on ``path/<cam>``, ``odom``, ``gps/dgps``), or lane tracking alone on the front path."""
