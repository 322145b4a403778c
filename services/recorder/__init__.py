"""Recorder: every recorded topic of a session into one MCAP file."""
