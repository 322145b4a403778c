"""Perception: the path network on the active cameras, publishing path/<cam>."""
