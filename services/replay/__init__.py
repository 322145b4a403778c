"""Replay: publish a recording back onto the bus with its original timing."""
